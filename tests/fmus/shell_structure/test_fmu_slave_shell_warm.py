"""The shell FMU warm-starts a retry after fmi2SetFMUstate from the previous attempt."""
import numpy as np
from fmu_fixtures import shell_fmu  # noqa: F401
from master.fmi.fmu_handle import FmuHandle
from test_fmu_slave_shell import run


def test_retry_after_rollback_is_warm_started(shell_fmu):
    h = 5e-4
    with FmuHandle(shell_fmu, "a") as fmu, FmuHandle(shell_fmu, "b") as cold:
        for f in (fmu, cold):
            f.initialize(parameters={"max_substep": 5e-4})
        n = fmu.array_size("p")
        p = np.linspace(20.0, 60.0, n)
        run(fmu, p, 40, h)
        saved = fmu.get_state()
        blob = fmu.serialize_state(saved)
        run(fmu, p * 1.01, 1, h, t0=40 * h)
        first_its = fmu.get("newton_iterations")
        fmu.set_state(saved)
        run(fmu, p * 1.001, 1, h, t0=40 * h)
        warm = fmu.get_array("uz")
        warm_its = fmu.get("newton_iterations")
        cold.set_state(cold.deserialize_state(blob))
        run(cold, p * 1.001, 1, h, t0=40 * h)
        cold_uz = cold.get_array("uz")
        cold_its = cold.get("newton_iterations")
        print("iterations first", first_its, "warm", warm_its, "cold", cold_its,
              "max |uz| / h", np.abs(cold_uz).max() / 1.6e-3,
              "rel diff", np.abs(warm - cold_uz).max() / np.abs(cold_uz).max())
        assert np.abs(warm - cold_uz).max() <= 1e-6 * np.abs(cold_uz).max()
        assert warm_its < cold_its
