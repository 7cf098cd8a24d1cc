/*
 * The FMI 2.0 API (Model Exchange and Co-Simulation) of every fmi-pd plant.
 *
 * A model supplies only its variable tables (generated from model.toml) and
 * model_equations(); the FMI logic both versions share is in model_support.c: the call
 * sequence of the standard's state machines (a call in the wrong state returns fmi2Error and
 * logs why), value-reference checks, NaN/Inf checks naming the variable, fixed-step RK4
 * sub-stepping for doStep, FMU states and their serialization, and directional derivatives by
 * central differences. This file is the FMI 2.0 surface over it: the statuses of FMI 2.0, its
 * modes and the table of the states in which each function may be called, its logger and
 * memory callbacks, and the functions only FMI 2.0 has.
 *
 * The types and the function declarations are those of the standard's own header
 * fmi2Functions.h (the build takes it from fmpy), which also marks every FMI function for
 * export: built with -fvisibility=hidden, the library exports the FMI API and nothing else.
 */
#include "fmi2Functions.h"
#include "fmi_pd_model.h"
#include "model_support.h"

/* The modes of the FMI 2.0 state machines (sections 3.2.3 and 4.2.4), in the bits between
   the states both versions have (model_support.h). */
enum {
    InitializationMode = 1 << 2,
    EventMode = 1 << 3,
    ContinuousTimeMode = 1 << 4,
    StepComplete = 1 << 5,
    StepFailed = 1 << 6
};

#define ANY_BUT_FATAL                                                                        \
    (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete |       \
     StepFailed | Terminated | ErrorState)
#define INITIALIZED (InitializationMode | EventMode | ContinuousTimeMode | StepComplete)
#define READABLE (INITIALIZED | StepFailed | Terminated | ErrorState)
#define SET_STATES (Instantiated | InitializationMode | EventMode | ContinuousTimeMode | StepComplete)

/* The states in which each function of an instance may be called, and ME_ONLY or CS_ONLY for
   a function of one interface (see allowed()); BEGIN_FUNCTION(F) checks a call of F against
   MASK_F. */
#define MASK_fmi2SetDebugLogging ANY_BUT_FATAL
#define MASK_fmi2SetupExperiment Instantiated
#define MASK_fmi2EnterInitializationMode Instantiated
#define MASK_fmi2ExitInitializationMode InitializationMode
#define MASK_fmi2Terminate (EventMode | ContinuousTimeMode | StepComplete | StepFailed)
#define MASK_fmi2Reset ANY_BUT_FATAL

#define MASK_fmi2GetReal READABLE
#define MASK_fmi2GetInteger READABLE
#define MASK_fmi2GetBoolean READABLE
#define MASK_fmi2GetString READABLE
#define MASK_fmi2SetReal SET_STATES
#define MASK_fmi2SetInteger SET_STATES
#define MASK_fmi2SetBoolean SET_STATES
#define MASK_fmi2SetString SET_STATES

#define MASK_fmi2GetFMUstate ANY_BUT_FATAL
#define MASK_fmi2SetFMUstate ANY_BUT_FATAL
#define MASK_fmi2FreeFMUstate ANY_BUT_FATAL
#define MASK_fmi2SerializedFMUstateSize ANY_BUT_FATAL
#define MASK_fmi2SerializeFMUstate ANY_BUT_FATAL
#define MASK_fmi2DeSerializeFMUstate ANY_BUT_FATAL
#define MASK_fmi2GetDirectionalDerivative (INITIALIZED | StepFailed | Terminated)

#define MASK_fmi2EnterEventMode (EventMode | ContinuousTimeMode | ME_ONLY)
#define MASK_fmi2NewDiscreteStates (EventMode | ME_ONLY)
#define MASK_fmi2EnterContinuousTimeMode (EventMode | ME_ONLY)
#define MASK_fmi2CompletedIntegratorStep (ContinuousTimeMode | ME_ONLY)
#define MASK_fmi2SetTime (EventMode | ContinuousTimeMode | ME_ONLY)
#define MASK_fmi2SetContinuousStates (EventMode | ContinuousTimeMode | ME_ONLY)
#define MASK_fmi2GetDerivatives (READABLE | ME_ONLY)
#define MASK_fmi2GetEventIndicators (READABLE | ME_ONLY)
#define MASK_fmi2GetContinuousStates (READABLE | ME_ONLY)
#define MASK_fmi2GetNominalsOfContinuousStates (Instantiated | READABLE | ME_ONLY)

#define MASK_fmi2SetRealInputDerivatives (InitializationMode | StepComplete)
#define MASK_fmi2GetRealOutputDerivatives READABLE
#define MASK_fmi2DoStep (StepComplete | CS_ONLY)
#define MASK_fmi2CancelStep (StepComplete | StepFailed)
#define MASK_fmi2GetStatus READABLE
#define MASK_fmi2GetRealStatus READABLE
#define MASK_fmi2GetIntegerStatus READABLE
#define MASK_fmi2GetBooleanStatus READABLE
#define MASK_fmi2GetStringStatus READABLE

typedef struct {
    Instance shared; /* first: an fmi2Component is also an Instance */
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocate_memory;
    fmi2CallbackFreeMemory free_memory;
    fmi2ComponentEnvironment environment;
} Fmi2Instance;

/* The FMI 2.0 status of a result of the shared logic. */
static fmi2Status fmi2_status(Status status) { return status == OK ? fmi2OK : fmi2Error; }

/* The start of FMI function F of instance `c`: `function` is F's name and `m` the instance;
   a call that MASK_F does not allow logs why and returns fmi2Error. */
#define BEGIN_FUNCTION(F)                                                                    \
    const char *const function = #F;                                                         \
    Instance *const m = (Instance *)c;                                                       \
    if (!allowed(m, function, MASK_##F)) return fmi2Error

/* A NULL argument `p` (`what`) of `function` is an error. */
#define REQUIRE_POINTER(p, what)                                                             \
    if ((p) == NULL) return fmi2_status(null_argument(m, function, (what)))

/* ------------------------------------------------- what the shared logic needs -- */

static void log_fmi2(const Instance *m, Status status, LogCategory category, const char *message)
{
    const Fmi2Instance *instance = (const Fmi2Instance *)m;
    char escaped[2 * MESSAGE_SIZE];
    size_t i, j = 0;
    if (instance->logger == NULL) return;
    /* The logger's message is a printf format for the importer; many importers (fmpy among
       them) take it as the final text. Escaping '%' makes both readings print the same. */
    for (i = 0; message[i] != '\0'; i++) {
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    instance->logger(instance->environment, m->instance_name, fmi2_status(status),
                     log_category_names[category], escaped);
}

static void *allocate_fmi2(const Instance *m, size_t size)
{
    return ((const Fmi2Instance *)m)->allocate_memory(1, size);
}

static void release_fmi2(const Instance *m, void *memory)
{
    ((const Fmi2Instance *)m)->free_memory(memory);
}

const FmiVersion fmi_version = {
    .prefix = "fmi2",
    .state_argument = "FMUstate",
    .n_states_argument = "nx",
    .n_indicators_argument = "ni",
    .seed_argument = "dvKnown",
    .has_time_variable = 0,
    .has_arrays = 0,
    .boolean_size = sizeof(fmi2Boolean),
    .event_mode = EventMode,
    .serial_magic = 0x46504d44u, /* "FPMD" */
    .before_initialization = Instantiated | InitializationMode,
    .state_names = {"start/end", "instantiated", "initialization mode", "event mode",
                    "continuous-time mode", "step complete", "step failed", "terminated",
                    "error", "fatal"},
    .log = log_fmi2,
    .allocate = allocate_fmi2,
    .release = release_fmi2};

/* ------------------------------------------------------------- common functions -- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    BEGIN_FUNCTION(fmi2SetDebugLogging);
    return fmi2_status(set_debug_logging(m, function, loggingOn, nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Fmi2Instance *instance;
    Instance *m;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL; /* without callbacks there is no way to allocate or to say why */
    instance = (Fmi2Instance *)functions->allocateMemory(1, sizeof(Fmi2Instance));
    if (instance == NULL) return NULL;
    instance->logger = functions->logger;
    instance->allocate_memory = functions->allocateMemory;
    instance->free_memory = functions->freeMemory;
    instance->environment = functions->componentEnvironment;
    m = &instance->shared;
    init_instance(m, instanceName, fmuType == fmi2ModelExchange ? MODEL_EXCHANGE : CO_SIMULATION,
                  loggingOn);
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        error(m, "fmi2Instantiate: unknown fmuType %d", (int)fmuType);
        instance->free_memory(instance);
        return NULL;
    }
    if (instantiated(m, "fmi2Instantiate", "GUID", fmuGUID) != OK) {
        instance->free_memory(instance);
        return NULL;
    }
    return instance;
}

void fmi2FreeInstance(fmi2Component c)
{
    Fmi2Instance *instance = (Fmi2Instance *)c;
    if (instance == NULL) return;
    log_call(&instance->shared, "fmi2FreeInstance");
    instance->free_memory(instance);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN_FUNCTION(fmi2SetupExperiment);
    (void)toleranceDefined;
    (void)tolerance;
    return fmi2_status(set_start_time(m, function, startTime, stopTimeDefined, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN_FUNCTION(fmi2EnterInitializationMode);
    m->s.state = InitializationMode;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN_FUNCTION(fmi2ExitInitializationMode);
    if (exit_initialization(m, function) != OK) return fmi2Error;
    m->s.state = m->type == MODEL_EXCHANGE ? EventMode : StepComplete;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN_FUNCTION(fmi2Terminate);
    m->s.state = Terminated;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN_FUNCTION(fmi2Reset);
    reset_instance(m);
    return fmi2OK;
}

/* --------------------------------------------------------- getting and setting -- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    BEGIN_FUNCTION(fmi2GetReal);
    return fmi2_status(get_reals(m, function, vr, nvr, value, nvr));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    BEGIN_FUNCTION(fmi2SetReal);
    return fmi2_status(set_reals(m, function, vr, nvr, value, nvr));
}

/* Integer and Boolean variables (outputs: they are computed, so setting them is an error). */
#define GET_SET(Type, TYPE)                                                                  \
    fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,     \
                             fmi2##Type value[])                                             \
    {                                                                                        \
        BEGIN_FUNCTION(fmi2Get##Type);                                                       \
        return fmi2_status(get_values(m, function, TYPE, vr, nvr, value, nvr));              \
    }                                                                                        \
    fmi2Status fmi2Set##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,     \
                             const fmi2##Type value[])                                       \
    {                                                                                        \
        BEGIN_FUNCTION(fmi2Set##Type);                                                       \
        return fmi2_status(set_values(m, function, TYPE, vr, nvr, value, nvr));              \
    }

GET_SET(Integer, TYPE_INTEGER)
GET_SET(Boolean, TYPE_BOOLEAN)

/* The plants have no String variables: any value reference is unknown. */
static fmi2Status no_strings(const Instance *m, const char *function,
                             const fmi2ValueReference vr[], size_t nvr)
{
    if (nvr == 0) return fmi2OK;
    REQUIRE_POINTER(vr, "the value-reference array");
    return fmi2_status(error(m, "%s: unknown value reference %u (this FMU has no String "
                                "variables)",
                             function, vr[0]));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    BEGIN_FUNCTION(fmi2GetString);
    (void)value;
    return no_strings(m, function, vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    BEGIN_FUNCTION(fmi2SetString);
    (void)value;
    return no_strings(m, function, vr, nvr);
}

/* ----------------------------------------------------------------- FMU states -- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN_FUNCTION(fmi2GetFMUstate);
    return fmi2_status(get_fmu_state(m, function, FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN_FUNCTION(fmi2SetFMUstate);
    return fmi2_status(set_fmu_state(m, function, FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN_FUNCTION(fmi2FreeFMUstate);
    return fmi2_status(free_fmu_state(m, function, FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN_FUNCTION(fmi2SerializedFMUstateSize);
    return fmi2_status(serialized_size(m, function, FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    BEGIN_FUNCTION(fmi2SerializeFMUstate);
    return fmi2_status(serialize_state(m, function, FMUstate, serializedState, size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    BEGIN_FUNCTION(fmi2DeSerializeFMUstate);
    return fmi2_status(deserialize_state(m, function, serializedState, size, FMUstate));
}

/* ---------------------------------------------------- directional derivatives -- */

/* dvUnknown = (d unknown / d known) dvKnown, by central differences on a copy. */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    BEGIN_FUNCTION(fmi2GetDirectionalDerivative);
    return fmi2_status(directional_derivative(m, function, vUnknown_ref, nUnknown, dvUnknown,
                                              nUnknown, vKnown_ref, nKnown, dvKnown, nKnown));
}

/* ------------------------------------------------------------- Model Exchange -- */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    BEGIN_FUNCTION(fmi2EnterEventMode);
    m->s.state = EventMode;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    BEGIN_FUNCTION(fmi2NewDiscreteStates);
    REQUIRE_POINTER(eventInfo, "eventInfo");
    if (update(m, function) != OK) return fmi2Error;
    eventInfo->newDiscreteStatesNeeded = fmi2False; /* no state events; discrete inputs */
    eventInfo->terminateSimulation = termination_requested(m) ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    BEGIN_FUNCTION(fmi2EnterContinuousTimeMode);
    m->s.state = ContinuousTimeMode;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    BEGIN_FUNCTION(fmi2CompletedIntegratorStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_POINTER(enterEventMode, "enterEventMode");
    REQUIRE_POINTER(terminateSimulation, "terminateSimulation");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    if (update(m, function) != OK) return fmi2Error;
    if (termination_requested(m)) *terminateSimulation = fmi2True;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    BEGIN_FUNCTION(fmi2SetTime);
    return fmi2_status(set_time(m, function, time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    BEGIN_FUNCTION(fmi2SetContinuousStates);
    return fmi2_status(set_continuous_states(m, function, x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    BEGIN_FUNCTION(fmi2GetDerivatives);
    return fmi2_status(get_derivatives(m, function, derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    BEGIN_FUNCTION(fmi2GetEventIndicators);
    (void)eventIndicators;
    return fmi2_status(no_event_indicators(m, function, ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    BEGIN_FUNCTION(fmi2GetContinuousStates);
    return fmi2_status(get_continuous_states(m, function, x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    BEGIN_FUNCTION(fmi2GetNominalsOfContinuousStates);
    return fmi2_status(get_nominals(m, function, x_nominal, nx));
}

/* --------------------------------------------------------------- Co-Simulation -- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    BEGIN_FUNCTION(fmi2SetRealInputDerivatives);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr == 0) return fmi2OK;
    return fmi2_status(error(m, "%s: this FMU does not interpolate inputs "
                                "(canInterpolateInputs = false)",
                             function));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    BEGIN_FUNCTION(fmi2GetRealOutputDerivatives);
    (void)vr;
    (void)order;
    (void)value;
    return fmi2_status(no_output_derivatives(m, function, nvr));
}

/* Advance from the communication point by h with ceil(h / solver_step) equal RK4 substeps.
   A model that asks to end the simulation at the end of the step returns fmi2Discard, and
   fmi2GetBooleanStatus(fmi2Terminated) says so (the step itself is complete:
   fmi2LastSuccessfulTime is its end). */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN_FUNCTION(fmi2DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (do_step(m, function, currentCommunicationPoint, communicationStepSize) != OK)
        return fmi2Error;
    if (termination_requested(m)) {
        m->terminated = 1;
        m->s.state = StepFailed;
        return fmi2Discard;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN_FUNCTION(fmi2CancelStep);
    return fmi2_status(
        error(m, "%s: doStep never runs asynchronously here; nothing to cancel", function));
}

#define NO_KIND (-1) /* a status function of which no kind is provided */

/* The checks of the status functions: `kind` must be the one `provided`, `value` where its
   status goes. */
static fmi2Status status_of_kind(const Instance *m, const char *function, fmi2StatusKind kind,
                                 int provided, const void *value)
{
    if (provided != NO_KIND) {
        REQUIRE_POINTER(value, "value");
    }
    if ((int)kind != provided)
        return fmi2_status(error(m, "%s: status kind %d is not provided", function, (int)kind));
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    fmi2Status status;
    BEGIN_FUNCTION(fmi2GetStatus);
    status = status_of_kind(m, function, s, fmi2DoStepStatus, value);
    if (status == fmi2OK) *value = m->s.state == ErrorState ? fmi2Error : fmi2OK;
    return status;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    fmi2Status status;
    BEGIN_FUNCTION(fmi2GetRealStatus);
    status = status_of_kind(m, function, s, fmi2LastSuccessfulTime, value);
    if (status == fmi2OK) *value = m->last_successful_time;
    return status;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN_FUNCTION(fmi2GetIntegerStatus);
    return status_of_kind(m, function, s, NO_KIND, value);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    fmi2Status status;
    BEGIN_FUNCTION(fmi2GetBooleanStatus);
    status = status_of_kind(m, function, s, fmi2Terminated, value);
    if (status == fmi2OK) *value = m->terminated ? fmi2True : fmi2False;
    return status;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN_FUNCTION(fmi2GetStringStatus);
    return status_of_kind(m, function, s, NO_KIND, value);
}
