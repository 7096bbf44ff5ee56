"""fmu_support: common infrastructure of this project's FMUs.

- `fmu_support.shell`: `ShellSlave`, the base class of every FMU script
  (imported as ``Fmi2Slave``), `ModelError` and resource readers. Runs inside
  FMUs: needs only numpy and the bundled pythonfmu.
- `fmu_support.testbed_controller_shell`, `fmu_support.quad6_controller_shell`:
  the common shells of the testbed and of the 6-DOF controller FMUs (run inside them).
- `fmu_support.build`: `build_fmu`, which builds, injects the fmi2Error status
  shim (``status_shim.c``) and validates. Build time only (pythonfmu, fmpy).
- `fmu_support.bundle`: the modules an FMU carries (its script's import
  closure, vendored under a package name of its own). Build time only.

Nothing is imported here, so that ``import fmu_support.shell`` inside an FMU
never pulls in build-time dependencies.
"""
