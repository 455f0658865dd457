"""FMI access: the one handle around an FMU instance (:mod:`~master.fmi.fmu_handle`), the
coupling's view of an FMU as a participant (:mod:`~master.fmi.participants`), the
deterministic build of both FMUs from a configuration (:mod:`~master.fmi.build`) and the
cache of builds keyed on configuration and code (:mod:`~master.fmi.cache`)."""
