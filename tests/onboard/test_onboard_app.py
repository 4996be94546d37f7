"""The exported app folder: its files, the version id in the C, the app file parsing as C
against stub firmware headers (a syntax check, not a firmware build), the export's refusals."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import pytest
from onboard_kit import REPO_POLICIES, compiler

from cfrl.errors import ConfigError, OutputError
from cfrl.onboard.export import export_onboard
from cfrl.rl.common.registry import resolve

FILES = {"Makefile", "Kbuild", "app-config", "README.txt", "src/Kbuild", "src/policy.h", "src/policy.c",
         "src/cfrl_policy_app.c"}

# The subset of the firmware's API the app uses, declared just enough for the compiler to
# check the app's syntax and types; written for this test, not taken from the firmware.
STUBS = {
    "FreeRTOS.h": "#include <stdint.h>\n#define M2T(ms) ((uint32_t)(ms))\n",
    "task.h": "#include <stdint.h>\nvoid vTaskDelay(uint32_t ticks);\n",
    "app.h": "void appMain(void);\n",
    "stabilizer_types.h": """#include <stdint.h>
#include <stdbool.h>
#define RATE_MAIN_LOOP 1000
#define ATTITUDE_RATE 500
#define RATE_DO_EXECUTE(RATE_HZ, TICK) ((TICK) % (RATE_MAIN_LOOP / (RATE_HZ)) == 0)
typedef uint32_t stabilizerStep_t;
typedef struct { float x, y, z; } vec3_t;
typedef struct { float x, y, z, w; } quat_t;
typedef struct { float roll, pitch, yaw; } attitude_t;
typedef struct { attitude_t attitude; quat_t attitudeQuaternion; vec3_t position; vec3_t velocity;
                 vec3_t acc; } state_t;
typedef struct { vec3_t acc; vec3_t gyro; vec3_t mag; } sensorData_t;
typedef struct { attitude_t attitudeRate; float thrust; } setpoint_t;
typedef enum { controlModeLegacy = 0, controlModeForceTorque = 1, controlModeForce = 2 } control_mode_t;
typedef struct {
  union {
    struct { int16_t roll; int16_t pitch; int16_t yaw; float thrust; };
    struct { float thrustSi; float torque[3]; };
    float normalizedForces[4];
  };
  control_mode_t controlMode;
} control_t;
""",
    "controller.h": """#include "stabilizer_types.h"
void controllerOutOfTreeInit(void);
bool controllerOutOfTreeTest(void);
void controllerOutOfTree(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                         const state_t *state, const stabilizerStep_t stabilizerStep);
""",
    "controller_pid.h": """#include "stabilizer_types.h"
void controllerPid(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                   const state_t *state, const stabilizerStep_t stabilizerStep);
""",
    "crtp.h": "#include <stdbool.h>\nbool crtpIsConnected(void);\n",
    "crtp_commander_high_level.h": "int crtpCommanderHighLevelLand(const float absoluteHeight_m,\n"
                                   "                               const float duration_s);\n",
    "attitude_controller.h": """#include <stdint.h>
void attitudeControllerInit(const float updateDt);
void attitudeControllerCorrectRatePID(float rollRateActual, float pitchRateActual, float yawRateActual,
                                      float rollRateDesired, float pitchRateDesired, float yawRateDesired);
void attitudeControllerGetActuatorOutput(int16_t *roll, int16_t *pitch, int16_t *yaw);
void attitudeControllerCorrectAttitudePID(float rollActual, float pitchActual, float yawActual,
                                          float rollDesired, float pitchDesired, float yawDesired,
                                          float *rollRate, float *pitchRate, float *yawRate);
float attitudeControllerGetYawMaxDelta(void);
""",
    "param.h": """#include <stdint.h>
typedef struct { uint16_t id; uint16_t ptr; } paramVarId_t;
paramVarId_t paramGetVarId(const char *group, const char *name);
void paramSetInt(paramVarId_t varid, int valuei);
#define PARAM_UINT8 1
#define PARAM_FLOAT 2
#define PARAM_GROUP_START(g) static const void *const param_##g[] = {
#define PARAM_ADD(type, name, address) (const void *)(address),
#define PARAM_GROUP_STOP(g) 0 }; const void *const *param_group_##g = param_##g;
""",
    "log.h": """#define LOG_FLOAT 1
#define LOG_UINT32 2
#define LOG_UINT8 3
#define LOG_GROUP_START(g) static const void *const log_##g[] = {
#define LOG_ADD(type, name, address) (const void *)(address),
#define LOG_GROUP_STOP(g) 0 }; const void *const *log_group_##g = log_##g;
""",
}


@pytest.fixture(scope="module", params=["v5", "v6"])
def app(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"app_{request.param}") / "app"
    return request.param, export_onboard(request.param, out, root=REPO_POLICIES), out


def test_app_folder_files_and_version_id(app) -> None:
    version, summary, out = app
    written = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert written == FILES == {f["path"] for f in summary["files"]}
    for f in summary["files"]:
        assert hashlib.sha256((out / f["path"]).read_bytes()).hexdigest() == f["sha256"]
    vid = resolve("hover", version, REPO_POLICIES).id
    assert summary["id"] == vid
    assert f'cfrl_policy_version[] = "{vid}"' in (out / "src/policy.c").read_text()
    assert vid in (out / "README.txt").read_text()
    cfg = (out / "app-config").read_text()
    assert "CONFIG_APP_ENABLE=y" in cfg and "CONFIG_CONTROLLER_OOT=y" in cfg
    assert "tools/make/oot.mk" in (out / "Makefile").read_text()
    app_c = (out / "src/cfrl_policy_app.c").read_text()
    for name in ("controllerOutOfTreeInit", "controllerOutOfTreeTest", "controllerOutOfTree(",
                 "PARAM_GROUP_START(cfrlpol)", "LOG_GROUP_START(cfrlpol)", "LOG_ADD(LOG_FLOAT, a3",
                 "RATE_DO_EXECUTE(CFRL_POLICY_CONTROL_HZ"):
        assert name in app_c
    # firmware structs only in the app file: policy.c includes nothing of the firmware's
    policy_c = (out / "src/policy.c").read_text()
    assert "state_t" not in policy_c and "sensorData_t" not in policy_c
    assert [ln for ln in policy_c.splitlines() if ln.startswith("#include")] == [
        "#include <math.h>", '#include "policy.h"']
    if summary["approach"] == "rates":
        assert "attitudeControllerCorrectRatePID" in app_c and "motorPowerSet" not in app_c
    else:
        assert '"motorPowerSet", "m4"' in app_c and "attitudeController" not in app_c


@pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc or cc) on PATH")
def test_app_source_parses_against_stub_headers(app, tmp_path: Path) -> None:
    """Syntax and types only, against the stubs above: NOT a firmware build."""
    _, _, out = app
    for name, text in STUBS.items():
        guard = "STUB_" + name.replace(".", "_").upper()
        (tmp_path / name).write_text(f"#ifndef {guard}\n#define {guard}\n{text}#endif\n")
    r = subprocess.run(["nice", "-n", "19", compiler(), "-fsyntax-only", "-std=c11", "-Wall", "-Wextra",
                        "-Werror", "-I", str(tmp_path), "-I", str(out / "src"),
                        str(out / "src/cfrl_policy_app.c")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_export_refuses_non_empty_dir_and_closed_loop(tmp_path: Path) -> None:
    out = tmp_path / "app"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    with pytest.raises(OutputError, match="not empty"):
        export_onboard("v6", out, root=REPO_POLICIES)
    export_onboard("v6", out, overwrite=True, root=REPO_POLICIES)
    assert (out / "mine.txt").read_text() == "keep me" and (out / "src/policy.c").is_file()
    with pytest.raises(ConfigError, match="only low-level policies"):
        export_onboard("v1", tmp_path / "other", root=REPO_POLICIES)
    assert not (tmp_path / "other").exists()


def test_cli_export(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    from cfrl.cli.main import run

    monkeypatch.setenv("CFRL_POLICIES", str(REPO_POLICIES))
    assert run(["policies", "export", "v5", "--onboard", str(tmp_path / "a"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["command"] == "policies export" and {f["path"] for f in s["files"]} == FILES
    assert run(["policies", "export", "v5", "--onboard", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not empty" in err[0]
    assert run(["policies", "export", "v1", "--onboard", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "only low-level policies" in err[0]
