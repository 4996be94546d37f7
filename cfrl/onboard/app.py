"""The out-of-tree controller app around a policy's C: the files of the app folder.

Written by cfrl from the firmware's documented API (the OOT controller hook of
``stabilizer_types.h`` / ``controller.h``, ``param.h``, ``log.h``, ``attitude_controller.h``,
the OOT build's ``tools/make/oot.mk``); no firmware file is copied.  Every access to a
firmware struct is in ``src/cfrl_policy_app.c``; ``src/policy.c`` stays plain C.

Units at the boundary: ``state_t`` position m, velocity m/s, ``attitudeQuaternion`` x y z w
(body to world); ``sensorData_t.gyro`` deg/s, converted to rad/s here.  rates: the body rates
go to the firmware's PID rate loop (500 Hz, the loop the twin trained against) in its legacy
pitch sign (gyro y negated, the desired pitch rate negated, as cflib's manual setpoint arrives),
the yaw rate integrated into the yaw target of the PID's attitude loop as the firmware's PID
controller flies a manual rate setpoint;
pure-rl: the four PWMs go to the firmware's ``motorPowerSet`` override, as a flight from the
host sends them.
"""

from __future__ import annotations

from cfrl.errors import ArtifactError
from cfrl.onboard.policy_c import c_float, policy_c
from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy

STABILIZER_HZ = 1000
"""The firmware's stabilizer tick (``RATE_MAIN_LOOP``)."""
APP_FILE = "src/cfrl_policy_app.c"


def _divider(policy: LowLevelPolicy) -> int:
    hz = policy.control_hz
    div = STABILIZER_HZ / hz
    if abs(div - round(div)) > 1e-9 or round(div) < 1:
        raise ArtifactError(f"a {hz:g} Hz policy does not divide the {STABILIZER_HZ} Hz stabilizer tick")
    return int(round(div))


def _output(policy: LowLevelPolicy) -> tuple[str, str, str]:
    """(state, init, per-tick command) C of the approach's action mapping."""
    if policy.approach == "pure-rl":
        state = """static paramVarId_t motorSetEnable;
static paramVarId_t motorSet[4];
static float pwm[4];
"""
        init = """    motorSetEnable = paramGetVarId("motorPowerSet", "enable");
    motorSet[0] = paramGetVarId("motorPowerSet", "m1");
    motorSet[1] = paramGetVarId("motorPowerSet", "m2");
    motorSet[2] = paramGetVarId("motorPowerSet", "m3");
    motorSet[3] = paramGetVarId("motorPowerSet", "m4");
"""
        tick = """    if (policyTick) {
        cfrl_policy_motor_pwm(action, hoverPwm, pwm);
        for (int i = 0; i < 4; i++) {
            /* truncated to counts, as a host flight's motorPowerSet writes are */
            paramSetInt(motorSet[i], (int)pwm[i]);
        }
        if (!overriding) {
            paramSetInt(motorSetEnable, 1);
            overriding = true;
        }
    }
    /* the motors follow motorPowerSet; the controller's own output stays idle */
    control->controlMode = controlModeLegacy;
    control->thrust = 0.0f;
    control->roll = 0;
    control->pitch = 0;
    control->yaw = 0;
"""
        return state, init, tick
    state = """static float thrustPwm;
static float ratesDps[3];
static float yawDesired;

static float capAngle(float angle)
{
    while (angle > 180.0f) {
        angle -= 360.0f;
    }
    while (angle < -180.0f) {
        angle += 360.0f;
    }
    return angle;
}
"""
    init = """    attitudeControllerInit(CFRL_ATTITUDE_DT);
"""
    tick = """    if (policyTick) {
        cfrl_policy_rate_command(action, hoverPwm, &thrustPwm, ratesDps);
    }
    if (RATE_DO_EXECUTE(ATTITUDE_RATE, stabilizerStep)) {
        /* as the firmware's PID controller flies a manual rate setpoint: roll and pitch rates
         * straight to the rate loop, the yaw rate integrated into the yaw target of the
         * attitude loop (the twin's BatchRateController does the same) */
        yawDesired = capAngle(yawDesired + ratesDps[2] * CFRL_ATTITUDE_DT);
        const float yawMaxDelta = attitudeControllerGetYawMaxDelta();
        if (yawMaxDelta != 0.0f) {
            const float delta = capAngle(yawDesired - state->attitude.yaw);
            if (delta > yawMaxDelta) {
                yawDesired = capAngle(state->attitude.yaw + yawMaxDelta);
            } else if (delta < -yawMaxDelta) {
                yawDesired = capAngle(state->attitude.yaw - yawMaxDelta);
            }
        }
        /* roll and pitch targets = their actual angles: those outputs are replaced by the
         * policy's rates, and a zero error keeps their integrators from winding up */
        float rollRate, pitchRate, yawRate;
        attitudeControllerCorrectAttitudePID(state->attitude.roll, state->attitude.pitch,
                                             state->attitude.yaw, state->attitude.roll,
                                             state->attitude.pitch, yawDesired,
                                             &rollRate, &pitchRate, &yawRate);
        /* the PID rate loop works in the legacy pitch sign: gyro y and the desired pitch
         * rate negated (the policy's pitch rate has the standard sign) */
        attitudeControllerCorrectRatePID(sensors->gyro.x, -sensors->gyro.y, sensors->gyro.z,
                                         ratesDps[0], -ratesDps[1], yawRate);
        attitudeControllerGetActuatorOutput(&control->roll, &control->pitch, &control->yaw);
        control->yaw = -control->yaw;
    }
    control->controlMode = controlModeLegacy;
    control->thrust = thrustPwm;
"""
    return state, init, tick


def app_source(policy: LowLevelPolicy) -> str:
    """``src/cfrl_policy_app.c``: the OOT controller running the policy."""
    div = _divider(policy)
    state, init, tick = _output(policy)
    arm = ("\n        yawDesired = state->attitude.yaw;" if policy.approach == "rates" else "")
    tx, ty, tz = (c_float(t) for t in policy.env.target)
    release = ("""        if (overriding) {
            paramSetInt(motorSetEnable, 0);
            overriding = false;
        }
""" if policy.approach == "pure-rl" else "")
    return f"""/* cfrl onboard policy {policy.name} ({policy.version_id}), approach {policy.approach}.
 * An out-of-tree controller (CONFIG_CONTROLLER_OOT, stabilizer.controller = OOT) that runs the
 * policy every {div} stabilizer ticks ({policy.control_hz:g} Hz). Arm with cfrlpol.enable = 1.
 * Written by cfrl from the firmware's documented API; do not edit. */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>

#include "FreeRTOS.h"
#include "task.h"

#include "app.h"
#include "controller.h"
#include "stabilizer_types.h"
#include "attitude_controller.h"
#include "controller_pid.h"
#include "crtp.h"
#include "crtp_commander_high_level.h"
#include "param.h"
#include "log.h"

#include "policy.h"

#define CFRL_DEG2RAD 0.017453292519943295f
/* the attitude loop's period, s (the firmware's ATTITUDE_UPDATE_DT lives in a private header) */
#define CFRL_ATTITUDE_DT (1.0f / ATTITUDE_RATE)
/* lost link: the landing's speed, m/s, and its shortest duration, s */
#define CFRL_LAND_SPEED 0.3f
#define CFRL_LAND_MIN_S 1.0f

static uint8_t enable;
static uint8_t running;
static uint8_t linkLost;
static float hoverPwm = {c_float(policy.hover_pwm)};
static float target[3] = {{{tx}, {ty}, {tz}}};
static float history[CFRL_POLICY_HISTORY * 4];
static float obs[CFRL_POLICY_OBS_DIM];
static float action[4];
static uint32_t steps;
static bool overriding;
{state}
void appMain(void)
{{
    /* the controller runs in the stabilizer task; the app task has nothing to do */
    while (1) {{
        vTaskDelay(M2T(2000));
    }}
}}

void controllerOutOfTreeInit(void)
{{
{init}    for (int i = 0; i < CFRL_POLICY_HISTORY * 4; i++) {{
        history[i] = 0.0f;
    }}
    running = 0;
    linkLost = 0;
}}

bool controllerOutOfTreeTest(void)
{{
    return true;
}}

static void idle(control_t *control)
{{
    control->controlMode = controlModeLegacy;
    control->thrust = 0.0f;
    control->roll = 0;
    control->pitch = 0;
    control->yaw = 0;
}}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                         const state_t *state, const stabilizerStep_t stabilizerStep)
{{
    if (enable && running && !crtpIsConnected()) {{
        /* the link is down mid-flight: stop the policy and land on the firmware's own
         * controller, the high-level commander's landing flown by its PID */
        enable = 0;
        linkLost = 1;
        crtpCommanderHighLevelLand(0.0f, fmaxf(CFRL_LAND_MIN_S, state->position.z / CFRL_LAND_SPEED));
    }}
    if (!enable) {{
{release}        running = 0;
        if (linkLost) {{
            controllerPid(control, setpoint, sensors, state, stabilizerStep);
            return;
        }}
        idle(control);
        return;
    }}
    if (!running) {{
        /* a new flight: an empty action history, as LowLevelPolicy.reset gives */
        for (int i = 0; i < CFRL_POLICY_HISTORY * 4; i++) {{
            history[i] = 0.0f;
        }}
        action[0] = action[1] = action[2] = action[3] = 0.0f;
        steps = 0;
        /* the override is (re)claimed at the first policy tick of every flight */
        overriding = false;
        linkLost = 0;
        running = 1;{arm}
    }}
    /* the first armed tick acts at once, then every divider's tick */
    const bool policyTick = steps == 0 || RATE_DO_EXECUTE(CFRL_POLICY_CONTROL_HZ, stabilizerStep);
    if (policyTick) {{
        const float pos[3] = {{state->position.x, state->position.y, state->position.z}};
        const float quat[4] = {{state->attitudeQuaternion.x, state->attitudeQuaternion.y,
                               state->attitudeQuaternion.z, state->attitudeQuaternion.w}};
        const float vel[3] = {{state->velocity.x, state->velocity.y, state->velocity.z}};
        const float omega[3] = {{sensors->gyro.x * CFRL_DEG2RAD, sensors->gyro.y * CFRL_DEG2RAD,
                                sensors->gyro.z * CFRL_DEG2RAD}};
        cfrl_policy_observe(pos, target, quat, vel, omega, history, obs);
        cfrl_policy_act(obs, action);
        cfrl_policy_push_history(history, action);
        steps++;
    }}
{tick}}}

PARAM_GROUP_START(cfrlpol)
PARAM_ADD(PARAM_UINT8, enable, &enable)
PARAM_ADD(PARAM_FLOAT, hover, &hoverPwm)
PARAM_ADD(PARAM_FLOAT, tx, &target[0])
PARAM_ADD(PARAM_FLOAT, ty, &target[1])
PARAM_ADD(PARAM_FLOAT, tz, &target[2])
PARAM_GROUP_STOP(cfrlpol)

LOG_GROUP_START(cfrlpol)
LOG_ADD(LOG_FLOAT, a0, &action[0])
LOG_ADD(LOG_FLOAT, a1, &action[1])
LOG_ADD(LOG_FLOAT, a2, &action[2])
LOG_ADD(LOG_FLOAT, a3, &action[3])
LOG_ADD(LOG_UINT32, steps, &steps)
LOG_ADD(LOG_UINT8, linkLost, &linkLost)
LOG_GROUP_STOP(cfrlpol)
"""


MAKEFILE = """# cfrl onboard policy app: an out-of-tree build against a crazyflie-firmware checkout.
# make CRAZYFLIE_BASE=/path/to/crazyflie-firmware
CRAZYFLIE_BASE ?= ../crazyflie-firmware

OOT_CONFIG := $(PWD)/app-config
EXTRA_CFLAGS += -I$(PWD)/src

include $(CRAZYFLIE_BASE)/tools/make/oot.mk
"""
KBUILD = "obj-y += src/\n"
SRC_KBUILD = "obj-y += cfrl_policy_app.o\nobj-y += policy.o\n"
APP_CONFIG = """CONFIG_APP_ENABLE=y
CONFIG_APP_PRIORITY=1
CONFIG_APP_STACKSIZE=350
CONFIG_CONTROLLER_OOT=y
"""


def _readme(policy: LowLevelPolicy) -> str:
    hover = ("This policy is centred on the drone's own hover command measured after a take-off\n"
             "(hover_pwm_from = takeoff): set cfrlpol.hover to that measurement before arming.\n\n"
             if policy.hover_from_takeoff else "")
    return f"""cfrl onboard policy app
=======================

Policy:   hover {policy.name}, approach {policy.approach}, {policy.control_hz:g} Hz
Version:  {policy.version_id}
Weights:  sha256 {policy.weights_sha256}

An out-of-tree controller for crazyflie-firmware (CONFIG_CONTROLLER_OOT) that runs this
low-level hover policy on the drone: src/policy.c is the network, the observation and the
action mapping in plain float32 C (written by cfrl, checked against the Python policy on the
host); src/cfrl_policy_app.c reads the firmware's state and sensors and writes its control.

Build (needs the ARM toolchain and a crazyflie-firmware checkout):

    make CRAZYFLIE_BASE=/path/to/crazyflie-firmware
    make cload CRAZYFLIE_BASE=/path/to/crazyflie-firmware

Fly: select the controller (stabilizer.controller = OOT), then arm the policy with the
parameter cfrlpol.enable = 1 (0 stops it and idles the motors). cfrlpol.hover is the PWM the
actions are centred on, cfrlpol.tx/ty/tz the target (m). The log group cfrlpol holds the
actions a0..a3, the number of policy steps and linkLost.

Lost link: when the firmware reports its link down (crtpIsConnected) while the policy flies,
the app stops the policy, asks the high-level commander to land and flies the firmware's PID
controller on its setpoints (linkLost = 1 until the next arming). Take off with the
high-level commander first: its hover setpoint feeds the supervisor's setpoint watchdog while
the host streams nothing.

{hover}Verified by cfrl: src/policy.c against the Python policy on recorded observations, and
the whole app built with the host compiler against cfrl's firmware-layout headers and flown by
cfrl's simulated firmware (sim://?app=DIR). Not yet built against the firmware itself nor
flown on a drone.
"""


def app_files(policy: LowLevelPolicy) -> dict[str, str]:
    """Every file of the app folder, by relative path."""
    c = policy_c(policy)
    return {"Makefile": MAKEFILE, "Kbuild": KBUILD, "app-config": APP_CONFIG,
            "README.txt": _readme(policy), "src/Kbuild": SRC_KBUILD, "src/policy.h": c.header,
            "src/policy.c": c.source, APP_FILE: app_source(policy)}
