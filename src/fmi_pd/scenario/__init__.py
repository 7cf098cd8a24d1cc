"""Scenarios: a TOML file describes a control loop, its design and its checks.

* :mod:`~fmi_pd.scenario.format`: the file format, loaded into a :class:`Scenario`;
* :mod:`~fmi_pd.scenario.expressions`: the small safe expression language;
* :mod:`~fmi_pd.scenario.runs`: the loop of a scenario, runs over the parameter box;
* :mod:`~fmi_pd.scenario.design_step`: the design (eq. 2, Theorem 2) of a scenario;
* :mod:`~fmi_pd.scenario.junit`, :mod:`~fmi_pd.scenario.reproduce`,
  :mod:`~fmi_pd.scenario.demo`: what the commands write.
"""
