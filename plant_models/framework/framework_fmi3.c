/*
 * The FMI 3.0 API (Model Exchange and Co-Simulation) of every fmi-pd plant: the FMI 3.0
 * counterpart of framework_fmi2.c, built from the same model.c and generated tables.
 *
 * A model supplies only its variable tables (generated from model.toml) and
 * model_equations(); the FMI logic both versions share is in model_support.c: the call
 * sequence of the standard's state machines (a call in the wrong state returns fmi3Error and
 * logs why), value-reference checks, NaN/Inf checks naming the variable, fixed-step RK4
 * sub-stepping for fmi3DoStep (the same code as for FMI 2.0, so both builds step
 * identically), FMU states and their serialization, and directional derivatives by central
 * differences. This file is the FMI 3.0 surface over it: the statuses of FMI 3.0, its modes
 * and the table of the states in which each function may be called, its logger, and the
 * functions only FMI 3.0 has.
 *
 * The types and the function declarations are those of the standard's own header
 * fmi3Functions.h (the build takes it from fmpy), which also marks every FMI function for
 * export: built with -fvisibility=hidden, the library exports the FMI API and nothing else.
 *
 * Value references are those of the FMI 2.0 build (the slots 0 .. N_VARIABLES - 1); an array
 * state is one Float64 array variable whose value reference is its first slot, and whose
 * values are its elements. The independent variable `time`, which FMI 3.0 requires to be
 * declared, has value reference TIME_VR = N_VARIABLES. Variables are Float64, Int32 or
 * Boolean. The plants have no state events, clocks or structural parameters, nor variables of
 * the other types: the functions for those exist (importers bind every FMI 3.0 function) and
 * return fmi3Error for anything but an empty request.
 */
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"
#include "fmi_pd_model.h"
#include "model_support.h"

/* The modes of the FMI 3.0 state machines (sections 3.2 and 4.2), in the bits between the
   states both versions have (model_support.h). */
enum {
    ConfigurationMode = 1 << 2, /* never entered: the plants have no structural parameters */
    InitializationMode = 1 << 3,
    EventMode = 1 << 4,
    ContinuousTimeMode = 1 << 5,
    StepMode = 1 << 6
};

#define ANY_BUT_FATAL                                                                        \
    (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode |          \
     Terminated | ErrorState)
#define INITIALIZED (InitializationMode | EventMode | ContinuousTimeMode | StepMode)
#define READABLE (INITIALIZED | Terminated | ErrorState)
#define SET_STATES (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepMode)

/* The states in which each function of an instance may be called, and ME_ONLY or CS_ONLY for
   a function of one interface (see allowed()); BEGIN_FUNCTION(F) checks a call of F against
   MASK_F. */
#define MASK_fmi3SetDebugLogging ANY_BUT_FATAL
#define MASK_fmi3EnterInitializationMode Instantiated
#define MASK_fmi3ExitInitializationMode InitializationMode
#define MASK_fmi3EnterEventMode (ContinuousTimeMode | StepMode)
#define MASK_fmi3Terminate (EventMode | ContinuousTimeMode | StepMode)
#define MASK_fmi3Reset ANY_BUT_FATAL

#define MASK_fmi3GetFloat32 READABLE
#define MASK_fmi3GetFloat64 READABLE
#define MASK_fmi3GetInt8 READABLE
#define MASK_fmi3GetUInt8 READABLE
#define MASK_fmi3GetInt16 READABLE
#define MASK_fmi3GetUInt16 READABLE
#define MASK_fmi3GetInt32 READABLE
#define MASK_fmi3GetUInt32 READABLE
#define MASK_fmi3GetInt64 READABLE
#define MASK_fmi3GetUInt64 READABLE
#define MASK_fmi3GetBoolean READABLE
#define MASK_fmi3GetString READABLE
#define MASK_fmi3GetBinary READABLE
#define MASK_fmi3GetClock READABLE
#define MASK_fmi3SetFloat32 SET_STATES
#define MASK_fmi3SetFloat64 SET_STATES
#define MASK_fmi3SetInt8 SET_STATES
#define MASK_fmi3SetUInt8 SET_STATES
#define MASK_fmi3SetInt16 SET_STATES
#define MASK_fmi3SetUInt16 SET_STATES
#define MASK_fmi3SetInt32 SET_STATES
#define MASK_fmi3SetUInt32 SET_STATES
#define MASK_fmi3SetInt64 SET_STATES
#define MASK_fmi3SetUInt64 SET_STATES
#define MASK_fmi3SetBoolean SET_STATES
#define MASK_fmi3SetString SET_STATES
#define MASK_fmi3SetBinary SET_STATES
#define MASK_fmi3SetClock SET_STATES

#define MASK_fmi3GetNumberOfVariableDependencies ANY_BUT_FATAL
#define MASK_fmi3GetVariableDependencies ANY_BUT_FATAL

#define MASK_fmi3GetFMUState ANY_BUT_FATAL
#define MASK_fmi3SetFMUState ANY_BUT_FATAL
#define MASK_fmi3FreeFMUState ANY_BUT_FATAL
#define MASK_fmi3SerializedFMUStateSize ANY_BUT_FATAL
#define MASK_fmi3SerializeFMUState ANY_BUT_FATAL
#define MASK_fmi3DeserializeFMUState ANY_BUT_FATAL

#define MASK_fmi3GetDirectionalDerivative (INITIALIZED | Terminated)
#define MASK_fmi3GetAdjointDerivative ANY_BUT_FATAL

#define MASK_fmi3EnterConfigurationMode (Instantiated | EventMode | StepMode)
#define MASK_fmi3ExitConfigurationMode ConfigurationMode

#define MASK_fmi3GetIntervalDecimal ANY_BUT_FATAL
#define MASK_fmi3GetIntervalFraction ANY_BUT_FATAL
#define MASK_fmi3GetShiftDecimal ANY_BUT_FATAL
#define MASK_fmi3GetShiftFraction ANY_BUT_FATAL
#define MASK_fmi3SetIntervalDecimal ANY_BUT_FATAL
#define MASK_fmi3SetIntervalFraction ANY_BUT_FATAL
#define MASK_fmi3SetShiftDecimal ANY_BUT_FATAL
#define MASK_fmi3SetShiftFraction ANY_BUT_FATAL

#define MASK_fmi3EvaluateDiscreteStates ANY_BUT_FATAL
#define MASK_fmi3UpdateDiscreteStates EventMode

#define MASK_fmi3EnterContinuousTimeMode (EventMode | ME_ONLY)
#define MASK_fmi3CompletedIntegratorStep (ContinuousTimeMode | ME_ONLY)
#define MASK_fmi3SetTime (EventMode | ContinuousTimeMode | ME_ONLY)
#define MASK_fmi3SetContinuousStates (EventMode | ContinuousTimeMode | ME_ONLY)
#define MASK_fmi3GetContinuousStateDerivatives (READABLE | ME_ONLY)
#define MASK_fmi3GetEventIndicators (READABLE | ME_ONLY)
#define MASK_fmi3GetContinuousStates (READABLE | ME_ONLY)
#define MASK_fmi3GetNominalsOfContinuousStates (Instantiated | READABLE | ME_ONLY)
#define MASK_fmi3GetNumberOfEventIndicators (ANY_BUT_FATAL | ME_ONLY)
#define MASK_fmi3GetNumberOfContinuousStates (ANY_BUT_FATAL | ME_ONLY)

#define MASK_fmi3EnterStepMode (EventMode | CS_ONLY)
#define MASK_fmi3GetOutputDerivatives (StepMode | EventMode | Terminated | ErrorState | CS_ONLY)
#define MASK_fmi3DoStep (StepMode | CS_ONLY)

#define MASK_fmi3ActivateModelPartition ANY_BUT_FATAL

typedef struct {
    Instance shared; /* first: an fmi3Instance is also an Instance */
    fmi3Boolean event_mode_used; /* Co-Simulation: the importer uses Event Mode */
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment environment;
} Fmi3Instance;

/* The FMI 3.0 status of a result of the shared logic. */
static fmi3Status fmi3_status(Status status) { return status == OK ? fmi3OK : fmi3Error; }

/* The start of FMI function F of `instance`: `function` is F's name and `m` the instance; a
   call that MASK_F does not allow logs why and returns fmi3Error. */
#define BEGIN_FUNCTION(F)                                                                    \
    const char *const function = #F;                                                         \
    Instance *const m = (Instance *)instance;                                                \
    if (!allowed(m, function, MASK_##F)) return fmi3Error

/* A NULL argument `p` (`what`) of `function` is an error. */
#define REQUIRE_POINTER(p, what)                                                             \
    if ((p) == NULL) return fmi3_status(null_argument(m, function, (what)))

/* ------------------------------------------------- what the shared logic needs -- */

static void log_fmi3(const Instance *m, Status status, LogCategory category, const char *message)
{
    const Fmi3Instance *instance = (const Fmi3Instance *)m;
    char text[MESSAGE_SIZE];
    if (instance->logger == NULL) return;
    /* FMI 3.0 messages are plain text (no printf format as in FMI 2.0): no escaping; the
       logger is not told the instance, the text names it. */
    snprintf(text, sizeof text, "%s: %s", m->instance_name, message);
    instance->logger(instance->environment, fmi3_status(status), log_category_names[category],
                     text);
}

static void *allocate_fmi3(const Instance *m, size_t size)
{
    (void)m;
    return calloc(1, size);
}

static void release_fmi3(const Instance *m, void *memory)
{
    (void)m;
    free(memory);
}

const FmiVersion fmi_version = {
    .prefix = "fmi3",
    .state_argument = "FMUState",
    .n_states_argument = "nContinuousStates",
    .n_indicators_argument = "nEventIndicators",
    .seed_argument = "seed",
    .has_time_variable = 1,
    .has_arrays = 1,
    .boolean_size = sizeof(fmi3Boolean),
    .event_mode = EventMode,
    .serial_magic = 0x33504d44u, /* "DMP3" */
    .before_initialization = Instantiated | InitializationMode,
    .state_names = {"start/end", "instantiated", "configuration mode", "initialization mode",
                    "event mode", "continuous-time mode", "step mode", "terminated", "error",
                    "fatal"},
    .log = log_fmi3,
    .allocate = allocate_fmi3,
    .release = release_fmi3};

/* ------------------------------------------------------------- common functions -- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    BEGIN_FUNCTION(fmi3SetDebugLogging);
    return fmi3_status(set_debug_logging(m, function, loggingOn, nCategories, categories));
}

static Fmi3Instance *instantiate(const char *function, Interface type, fmi3String instanceName,
                                 fmi3String instantiationToken, fmi3Boolean loggingOn,
                                 fmi3InstanceEnvironment environment,
                                 fmi3LogMessageCallback logMessage)
{
    Fmi3Instance *instance = (Fmi3Instance *)calloc(1, sizeof(Fmi3Instance));
    if (instance == NULL) {
        if (logMessage != NULL)
            logMessage(environment, fmi3Error, "logStatusError", "out of memory");
        return NULL;
    }
    instance->logger = logMessage;
    instance->environment = environment;
    init_instance(&instance->shared, instanceName, type, loggingOn);
    if (instantiated(&instance->shared, function, "instantiationToken", instantiationToken) !=
        OK) {
        free(instance);
        return NULL;
    }
    return instance;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    return instantiate("fmi3InstantiateModelExchange", MODEL_EXCHANGE, instanceName,
                       instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Fmi3Instance *instance;
    (void)resourcePath;
    (void)visible;
    /* doStep never returns early and never calls intermediateUpdate
       (providesIntermediateUpdate = false): these requests have nothing to act on. */
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    instance = instantiate("fmi3InstantiateCoSimulation", CO_SIMULATION, instanceName,
                           instantiationToken, loggingOn, instanceEnvironment, logMessage);
    if (instance != NULL) instance->event_mode_used = eventModeUsed;
    return instance;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    char message[256];
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage != NULL) {
        snprintf(message, sizeof message,
                 "%s: fmi3InstantiateScheduledExecution: %s supports Model Exchange and "
                 "Co-Simulation only, not Scheduled Execution",
                 instanceName ? instanceName : MODEL_IDENTIFIER, MODEL_IDENTIFIER);
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", message);
    }
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (instance == NULL) return;
    log_call((Instance *)instance, "fmi3FreeInstance");
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN_FUNCTION(fmi3EnterInitializationMode);
    (void)toleranceDefined;
    (void)tolerance;
    if (set_start_time(m, function, startTime, stopTimeDefined, stopTime) != OK) return fmi3Error;
    m->s.state = InitializationMode;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3ExitInitializationMode);
    if (exit_initialization(m, function) != OK) return fmi3Error;
    if (m->type == MODEL_EXCHANGE || ((Fmi3Instance *)m)->event_mode_used)
        m->s.state = EventMode;
    else
        m->s.state = StepMode;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3EnterEventMode);
    if (m->type == CO_SIMULATION && !((Fmi3Instance *)m)->event_mode_used)
        return fmi3_status(error(m, "%s: this Co-Simulation instance was instantiated with "
                                    "eventModeUsed = false",
                                 function));
    m->s.state = EventMode;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3Terminate);
    m->s.state = Terminated;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3Reset);
    reset_instance(m);
    return fmi3OK;
}

/* --------------------------------------------------------- getting and setting -- */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3GetFloat64);
    return fmi3_status(
        get_reals(m, function, valueReferences, nValueReferences, values, nValues));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3SetFloat64);
    return fmi3_status(
        set_reals(m, function, valueReferences, nValueReferences, values, nValues));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Int32 values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3GetInt32);
    return fmi3_status(get_values(m, function, TYPE_INTEGER, valueReferences, nValueReferences,
                                  values, nValues));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Int32 values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3SetInt32);
    return fmi3_status(set_values(m, function, TYPE_INTEGER, valueReferences, nValueReferences,
                                  values, nValues));
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3GetBoolean);
    return fmi3_status(get_values(m, function, TYPE_BOOLEAN, valueReferences, nValueReferences,
                                  values, nValues));
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3SetBoolean);
    return fmi3_status(set_values(m, function, TYPE_BOOLEAN, valueReferences, nValueReferences,
                                  values, nValues));
}

/* The plants have only Float64, Int32 and Boolean variables: a value reference of any other
   type is unknown. */
static fmi3Status no_variables_of_type(const Instance *m, const char *function,
                                       const char *type, const fmi3ValueReference vr[],
                                       size_t nvr)
{
    if (nvr == 0) return fmi3OK;
    REQUIRE_POINTER(vr, "the value-reference array");
    if (vr[0] < N_VARIABLES && model_variables[vr[0]].element == 0) {
        const char *actual = variable_type_name(model_variables[vr[0]].type);
        return fmi3_status(error(m, "%s: variable '%s' (value reference %u) is %s %s, not %s %s",
                                 function, model_variables[vr[0]].name, (unsigned)vr[0],
                                 article(actual), actual, article(type), type));
    }
    if (vr[0] == TIME_VR)
        return fmi3_status(error(m, "%s: 'time' (value reference %u) is a Float64, not %s %s",
                                 function, (unsigned)vr[0], article(type), type));
    return fmi3_status(error(m, "%s: unknown value reference %u (this FMU has 0..%u)",
                             function, (unsigned)vr[0], TIME_VR));
}

#define GET_SET_NONE(Type)                                                                   \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, fmi3##Type values[], size_t nValues)   \
    {                                                                                        \
        BEGIN_FUNCTION(fmi3Get##Type);                                                       \
        (void)values;                                                                        \
        (void)nValues;                                                                       \
        return no_variables_of_type(m, function, #Type, valueReferences, nValueReferences);  \
    }                                                                                        \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const fmi3##Type values[],             \
                             size_t nValues)                                                 \
    {                                                                                        \
        BEGIN_FUNCTION(fmi3Set##Type);                                                       \
        (void)values;                                                                        \
        (void)nValues;                                                                       \
        return no_variables_of_type(m, function, #Type, valueReferences, nValueReferences);  \
    }

GET_SET_NONE(Float32)
GET_SET_NONE(Int8)
GET_SET_NONE(UInt8)
GET_SET_NONE(Int16)
GET_SET_NONE(UInt16)
GET_SET_NONE(UInt32)
GET_SET_NONE(Int64)
GET_SET_NONE(UInt64)
GET_SET_NONE(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    BEGIN_FUNCTION(fmi3GetBinary);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_variables_of_type(m, function, "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3SetBinary);
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_variables_of_type(m, function, "Binary", valueReferences, nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    BEGIN_FUNCTION(fmi3GetClock);
    (void)values;
    return no_variables_of_type(m, function, "Clock", valueReferences, nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    BEGIN_FUNCTION(fmi3SetClock);
    (void)values;
    return no_variables_of_type(m, function, "Clock", valueReferences, nValueReferences);
}

/* ---------------------------------------------------------- variable dependencies -- */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    BEGIN_FUNCTION(fmi3GetNumberOfVariableDependencies);
    (void)nDependencies;
    return fmi3_status(error(m, "%s (value reference %u): not provided at run time; the "
                                "dependencies are in the ModelStructure of modelDescription.xml",
                             function, (unsigned)valueReference));
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    BEGIN_FUNCTION(fmi3GetVariableDependencies);
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return fmi3_status(error(m, "%s (value reference %u): not provided at run time; the "
                                "dependencies are in the ModelStructure of modelDescription.xml",
                             function, (unsigned)dependent));
}

/* ----------------------------------------------------------------- FMU states -- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN_FUNCTION(fmi3GetFMUState);
    return fmi3_status(get_fmu_state(m, function, FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    BEGIN_FUNCTION(fmi3SetFMUState);
    return fmi3_status(set_fmu_state(m, function, FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN_FUNCTION(fmi3FreeFMUState);
    return fmi3_status(free_fmu_state(m, function, FMUState));
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size)
{
    BEGIN_FUNCTION(fmi3SerializedFMUStateSize);
    return fmi3_status(serialized_size(m, function, FMUState, size));
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    BEGIN_FUNCTION(fmi3SerializeFMUState);
    return fmi3_status(serialize_state(m, function, FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    BEGIN_FUNCTION(fmi3DeserializeFMUState);
    return fmi3_status(deserialize_state(m, function, serializedState, size, FMUState));
}

/* ---------------------------------------------------------- partial derivatives -- */

/* sensitivity = (d unknowns / d knowns) seed, by central differences on a copy. */
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    BEGIN_FUNCTION(fmi3GetDirectionalDerivative);
    return fmi3_status(directional_derivative(m, function, unknowns, nUnknowns, sensitivity,
                                              nSensitivity, knowns, nKnowns, seed, nSeed));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    BEGIN_FUNCTION(fmi3GetAdjointDerivative);
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return fmi3_status(error(m, "%s: not provided (providesAdjointDerivatives = false); use "
                                "fmi3GetDirectionalDerivative",
                             function));
}

/* ------------------------------------------------------------ configuration mode -- */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3EnterConfigurationMode);
    return fmi3_status(error(m, "%s: this FMU has no structural parameters", function));
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3ExitConfigurationMode);
    return fmi3OK; /* unreachable: Configuration Mode is never entered */
}

/* ------------------------------------------------------------------------ clocks -- */

static fmi3Status no_clocks(const Instance *m, const char *function,
                            const fmi3ValueReference vr[], size_t nvr)
{
    if (nvr == 0) return fmi3OK;
    REQUIRE_POINTER(vr, "the value-reference array");
    return fmi3_status(error(m, "%s: value reference %u is not a clock (this FMU has no "
                                "clocks)",
                             function, (unsigned)vr[0]));
}

/* A clock function fmi3<Name>: `unused` voids the arguments after the value references. */
#define NO_CLOCKS(Name, unused, ...)                                                         \
    fmi3Status fmi3##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                          size_t nValueReferences, __VA_ARGS__)                              \
    {                                                                                        \
        BEGIN_FUNCTION(fmi3##Name);                                                          \
        unused;                                                                              \
        return no_clocks(m, function, valueReferences, nValueReferences);                    \
    }

NO_CLOCKS(GetIntervalDecimal, ((void)intervals, (void)qualifiers), fmi3Float64 intervals[],
          fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(GetIntervalFraction, ((void)counters, (void)resolutions, (void)qualifiers),
          fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
NO_CLOCKS(GetShiftDecimal, (void)shifts, fmi3Float64 shifts[])
NO_CLOCKS(GetShiftFraction, ((void)counters, (void)resolutions), fmi3UInt64 counters[],
          fmi3UInt64 resolutions[])
NO_CLOCKS(SetIntervalDecimal, (void)intervals, const fmi3Float64 intervals[])
NO_CLOCKS(SetIntervalFraction, ((void)counters, (void)resolutions), const fmi3UInt64 counters[],
          const fmi3UInt64 resolutions[])
NO_CLOCKS(SetShiftDecimal, (void)shifts, const fmi3Float64 shifts[])
NO_CLOCKS(SetShiftFraction, ((void)counters, (void)resolutions), const fmi3UInt64 counters[],
          const fmi3UInt64 resolutions[])

/* -------------------------------------------------------------- discrete states -- */

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3EvaluateDiscreteStates);
    return fmi3_status(error(m, "%s: not provided (providesEvaluateDiscreteStates = false; "
                                "this FMU has no discrete states)",
                             function));
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    BEGIN_FUNCTION(fmi3UpdateDiscreteStates);
    REQUIRE_POINTER(discreteStatesNeedUpdate, "discreteStatesNeedUpdate");
    REQUIRE_POINTER(terminateSimulation, "terminateSimulation");
    REQUIRE_POINTER(nominalsOfContinuousStatesChanged, "nominalsOfContinuousStatesChanged");
    REQUIRE_POINTER(valuesOfContinuousStatesChanged, "valuesOfContinuousStatesChanged");
    REQUIRE_POINTER(nextEventTimeDefined, "nextEventTimeDefined");
    REQUIRE_POINTER(nextEventTime, "nextEventTime");
    *discreteStatesNeedUpdate = fmi3False; /* no state events; discrete inputs */
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    if (update(m, function) != OK) return fmi3Error;
    if (termination_requested(m)) *terminateSimulation = fmi3True;
    return fmi3OK;
}

/* ------------------------------------------------------------- Model Exchange -- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3EnterContinuousTimeMode);
    m->s.state = ContinuousTimeMode;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    BEGIN_FUNCTION(fmi3CompletedIntegratorStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_POINTER(enterEventMode, "enterEventMode");
    REQUIRE_POINTER(terminateSimulation, "terminateSimulation");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    if (update(m, function) != OK) return fmi3Error;
    if (termination_requested(m)) *terminateSimulation = fmi3True;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    BEGIN_FUNCTION(fmi3SetTime);
    return fmi3_status(set_time(m, function, time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    BEGIN_FUNCTION(fmi3SetContinuousStates);
    return fmi3_status(
        set_continuous_states(m, function, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    BEGIN_FUNCTION(fmi3GetContinuousStateDerivatives);
    return fmi3_status(get_derivatives(m, function, derivatives, nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    BEGIN_FUNCTION(fmi3GetEventIndicators);
    (void)eventIndicators;
    return fmi3_status(no_event_indicators(m, function, nEventIndicators));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    BEGIN_FUNCTION(fmi3GetContinuousStates);
    return fmi3_status(
        get_continuous_states(m, function, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    BEGIN_FUNCTION(fmi3GetNominalsOfContinuousStates);
    return fmi3_status(get_nominals(m, function, nominals, nContinuousStates));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    BEGIN_FUNCTION(fmi3GetNumberOfEventIndicators);
    REQUIRE_POINTER(nEventIndicators, "nEventIndicators");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    BEGIN_FUNCTION(fmi3GetNumberOfContinuousStates);
    REQUIRE_POINTER(nContinuousStates, "nContinuousStates");
    *nContinuousStates = N_STATES;
    return fmi3OK;
}

/* --------------------------------------------------------------- Co-Simulation -- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN_FUNCTION(fmi3EnterStepMode);
    m->s.state = StepMode;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance,
                                    const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    BEGIN_FUNCTION(fmi3GetOutputDerivatives);
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    return fmi3_status(no_output_derivatives(m, function, nValueReferences));
}

/* Advance from the communication point by h with ceil(h / solver_step) equal RK4 substeps. */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    Status status;
    BEGIN_FUNCTION(fmi3DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_POINTER(eventHandlingNeeded, "eventHandlingNeeded");
    REQUIRE_POINTER(terminateSimulation, "terminateSimulation");
    REQUIRE_POINTER(earlyReturn, "earlyReturn");
    REQUIRE_POINTER(lastSuccessfulTime, "lastSuccessfulTime");
    *eventHandlingNeeded = fmi3False; /* the plants have no events */
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = m->s.time;
    status = do_step(m, function, currentCommunicationPoint, communicationStepSize);
    if (status == OK) {
        *lastSuccessfulTime = m->s.time;
        /* the model asks to end the simulation at the end of this (complete) step */
        if (termination_requested(m)) *terminateSimulation = fmi3True;
    }
    return fmi3_status(status);
}

/* ---------------------------------------------------------- Scheduled Execution -- */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    BEGIN_FUNCTION(fmi3ActivateModelPartition);
    (void)activationTime;
    return fmi3_status(error(m, "%s (clock %u): Scheduled Execution is not supported by this "
                                "FMU",
                             function, (unsigned)clockReference));
}
