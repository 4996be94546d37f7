"""The firmware headers an exported app includes, as the host builds it for the twin.

Written by cfrl from the firmware's documented API (``stabilizer_types.h``, ``imu_types.h``,
``controller.h``, ``attitude_controller.h``, ``param.h``/``param_logic.h``, ``log.h``,
FreeRTOS's ``vTaskDelay``): the structs keep the firmware's field order and types, so the
app's C reads the same bytes it reads on the STM32; the functions the app calls are declared
as the firmware declares them and implemented in :data:`SHIM_C` by calls into the Python twin
(function pointers :mod:`cfrl.onboard.host_build` sets).  Nothing else of the firmware is
declared: a macro or function the real headers lack is missing here too, so an app that
compiles on the host only because of a shortcut here would not.

``PARAM_GROUP_*`` / ``LOG_GROUP_*`` build a table of (name, type, address) the twin reads
to put the app's parameters and log variables in its TOCs (one group of each per app, as
cfrl's app has).  The type codes are the firmware's (``param.h``, ``log.h``).
"""

from __future__ import annotations

HEADERS: dict[str, str] = {
    "FreeRTOS.h": """#ifndef CFRL_HOST_FREERTOS_H
#define CFRL_HOST_FREERTOS_H
#include <stdint.h>
typedef uint32_t TickType_t;
#define M2T(X) ((TickType_t)(X))
#endif
""",
    "task.h": """#ifndef CFRL_HOST_TASK_H
#define CFRL_HOST_TASK_H
#include "FreeRTOS.h"
void vTaskDelay(const TickType_t xTicksToDelay);
#endif
""",
    "app.h": """#ifndef CFRL_HOST_APP_H
#define CFRL_HOST_APP_H
void appMain(void);
#endif
""",
    "stabilizer_types.h": """#ifndef CFRL_HOST_STABILIZER_TYPES_H
#define CFRL_HOST_STABILIZER_TYPES_H
#include <stdbool.h>
#include <stdint.h>
#include "imu_types.h"

typedef uint32_t stabilizerStep_t;

typedef struct attitude_s {
  uint32_t timestamp;
  float roll;
  float pitch;
  float yaw;
} attitude_t;

struct vec3_s {
  uint32_t timestamp;
  float x;
  float y;
  float z;
};
typedef struct vec3_s vector_t;
typedef struct vec3_s point_t;
typedef struct vec3_s velocity_t;
typedef struct vec3_s acc_t;
typedef struct vec3_s jerk_t;

typedef struct quaternion_s {
  union {
    struct { float q0; float q1; float q2; float q3; };
    struct { float x; float y; float z; float w; };
  };
} quaternion_t;

typedef struct baro_s {
  float pressure;
  float temperature;
  float asl;
} baro_t;

typedef struct sensorData_s {
  Axis3f acc;
  Axis3f gyro;
  Axis3f mag;
  baro_t baro;
  uint64_t interruptTimestamp;
} sensorData_t;

typedef struct state_s {
  attitude_t attitude;
  quaternion_t attitudeQuaternion;
  point_t position;
  velocity_t velocity;
  acc_t acc;
} state_t;

#define STABILIZER_NR_OF_MOTORS 4

typedef enum control_mode_e {
  controlModeLegacy = 0,
  controlModeForceTorque = 1,
  controlModeForce = 2,
} control_mode_t;

typedef struct control_s {
  union {
    struct { int16_t roll; int16_t pitch; int16_t yaw; float thrust; };
    struct {
      float thrustSi;
      union { float torque[3]; struct { float torqueX; float torqueY; float torqueZ; }; };
    };
    float normalizedForces[STABILIZER_NR_OF_MOTORS];
  };
  control_mode_t controlMode;
} control_t;

typedef enum mode_e { modeDisable = 0, modeAbs, modeVelocity } stab_mode_t;

typedef struct {
  stab_mode_t x;
  stab_mode_t y;
  stab_mode_t z;
  stab_mode_t roll;
  stab_mode_t pitch;
  stab_mode_t yaw;
  stab_mode_t quat;
} setpoint_mode_t;

typedef struct setpoint_s {
  uint32_t timestamp;
  attitude_t attitude;
  attitude_t attitudeRate;
  quaternion_t attitudeQuaternion;
  float thrust;
  point_t position;
  velocity_t velocity;
  acc_t acceleration;
  jerk_t jerk;
  bool velocity_body;
  setpoint_mode_t mode;
} setpoint_t;

#define RATE_1000_HZ 1000
#define RATE_500_HZ 500
#define RATE_250_HZ 250
#define RATE_100_HZ 100
#define RATE_50_HZ 50
#define RATE_25_HZ 25
#define RATE_MAIN_LOOP RATE_1000_HZ
#define ATTITUDE_RATE RATE_500_HZ
#define POSITION_RATE RATE_100_HZ
#define RATE_DO_EXECUTE(RATE_HZ, TICK) ((TICK % (RATE_MAIN_LOOP / RATE_HZ)) == 0)
#endif
""",
    "imu_types.h": """#ifndef CFRL_HOST_IMU_TYPES_H
#define CFRL_HOST_IMU_TYPES_H
typedef union {
  struct { float x; float y; float z; };
  float axis[3];
} Axis3f;
#endif
""",
    "controller.h": """#ifndef CFRL_HOST_CONTROLLER_H
#define CFRL_HOST_CONTROLLER_H
#include "stabilizer_types.h"
void controllerOutOfTreeInit(void);
bool controllerOutOfTreeTest(void);
void controllerOutOfTree(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                         const state_t *state, const stabilizerStep_t stabilizerStep);
#endif
""",
    "controller_pid.h": """#ifndef CFRL_HOST_CONTROLLER_PID_H
#define CFRL_HOST_CONTROLLER_PID_H
#include "stabilizer_types.h"
void controllerPidInit(void);
bool controllerPidTest(void);
void controllerPid(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                   const state_t *state, const stabilizerStep_t stabilizerStep);
#endif
""",
    "crtp.h": """#ifndef CFRL_HOST_CRTP_H
#define CFRL_HOST_CRTP_H
#include <stdbool.h>
bool crtpIsConnected(void);
#endif
""",
    "crtp_commander_high_level.h": """#ifndef CFRL_HOST_CRTP_COMMANDER_HIGH_LEVEL_H
#define CFRL_HOST_CRTP_COMMANDER_HIGH_LEVEL_H
int crtpCommanderHighLevelLand(const float absoluteHeight_m, const float duration_s);
#endif
""",
    "attitude_controller.h": """#ifndef CFRL_HOST_ATTITUDE_CONTROLLER_H
#define CFRL_HOST_ATTITUDE_CONTROLLER_H
#include <stdbool.h>
#include <stdint.h>
void attitudeControllerInit(const float updateDt);
void attitudeControllerCorrectAttitudePID(float eulerRollActual, float eulerPitchActual,
                                          float eulerYawActual, float eulerRollDesired,
                                          float eulerPitchDesired, float eulerYawDesired,
                                          float *rollRateDesired, float *pitchRateDesired,
                                          float *yawRateDesired);
void attitudeControllerCorrectRatePID(float rollRateActual, float pitchRateActual, float yawRateActual,
                                      float rollRateDesired, float pitchRateDesired,
                                      float yawRateDesired);
void attitudeControllerGetActuatorOutput(int16_t *roll, int16_t *pitch, int16_t *yaw);
float attitudeControllerGetYawMaxDelta(void);
#endif
""",
    "param.h": """#ifndef CFRL_HOST_PARAM_H
#define CFRL_HOST_PARAM_H
#include <stdint.h>
#define PARAM_1BYTE 0x00
#define PARAM_2BYTES 0x01
#define PARAM_4BYTES 0x02
#define PARAM_TYPE_INT (0x00 << 2)
#define PARAM_TYPE_FLOAT (0x01 << 2)
#define PARAM_SIGNED (0x00 << 3)
#define PARAM_UNSIGNED (0x01 << 3)
#define PARAM_UINT8 (PARAM_1BYTE | PARAM_TYPE_INT | PARAM_UNSIGNED)
#define PARAM_UINT32 (PARAM_4BYTES | PARAM_TYPE_INT | PARAM_UNSIGNED)
#define PARAM_FLOAT (PARAM_4BYTES | PARAM_TYPE_FLOAT | PARAM_SIGNED)
typedef struct paramVarId_s { uint16_t id; uint16_t ptr; } __attribute__((packed)) paramVarId_t;
paramVarId_t paramGetVarId(const char *group, const char *name);
void paramSetInt(paramVarId_t varid, int valuei);
int paramGetInt(paramVarId_t varid);
typedef struct { const char *name; int type; void *address; } cfrl_host_var_t;
#define PARAM_GROUP_START(NAME) \\
  const char cfrl_host_param_group[] = #NAME; \\
  const cfrl_host_var_t cfrl_host_params[] = {
#define PARAM_ADD(TYPE, NAME, ADDRESS) {#NAME, TYPE, (void *)(ADDRESS)},
#define PARAM_GROUP_STOP(NAME) {0, 0, 0}};
#endif
""",
    "log.h": """#ifndef CFRL_HOST_LOG_H
#define CFRL_HOST_LOG_H
#include <stdint.h>
#define LOG_UINT8 1
#define LOG_UINT16 2
#define LOG_UINT32 3
#define LOG_INT8 4
#define LOG_INT16 5
#define LOG_INT32 6
#define LOG_FLOAT 7
#define LOG_GROUP_START(NAME) \\
  const char cfrl_host_log_group[] = #NAME; \\
  const struct { const char *name; int type; void *address; } cfrl_host_logs[] = {
#define LOG_ADD(TYPE, NAME, ADDRESS) {#NAME, TYPE, (void *)(ADDRESS)},
#define LOG_GROUP_STOP(NAME) {0, 0, 0}};
#endif
""",
}

SHIM_C = """/* cfrl's host shim: the firmware functions an onboard app calls, answered by the twin. */
#include <stdint.h>
#include "FreeRTOS.h"
#include "task.h"
#include "param.h"
#include "attitude_controller.h"
#include "controller_pid.h"
#include "crtp.h"
#include "crtp_commander_high_level.h"

typedef struct {
  int (*param_id)(const char *group, const char *name);
  void (*param_set)(int id, int value);
  int (*param_get)(int id);
  void (*att_init)(float dt);
  void (*att_correct)(const float *in, float *out);
  void (*rate_correct)(const float *in);
  void (*actuator)(int16_t *out);
  float (*yaw_max_delta)(void);
  int (*link_up)(void);
  void (*pid)(uint32_t tick, float *out);
  int (*land)(float height, float duration);
} cfrl_host_api_t;

cfrl_host_api_t cfrl_host_api;

void vTaskDelay(const TickType_t ticks) { (void)ticks; }

paramVarId_t paramGetVarId(const char *group, const char *name)
{
  paramVarId_t v;
  const int id = cfrl_host_api.param_id(group, name);
  v.id = (uint16_t)(id < 0 ? 0xffff : id);
  v.ptr = 0;
  return v;
}

void paramSetInt(paramVarId_t varid, int valuei)
{
  if (varid.id != 0xffff) {
    cfrl_host_api.param_set(varid.id, valuei);
  }
}

int paramGetInt(paramVarId_t varid)
{
  return varid.id == 0xffff ? 0 : cfrl_host_api.param_get(varid.id);
}

void attitudeControllerInit(const float updateDt) { cfrl_host_api.att_init(updateDt); }

void attitudeControllerCorrectAttitudePID(float rollActual, float pitchActual, float yawActual,
                                          float rollDesired, float pitchDesired, float yawDesired,
                                          float *rollRate, float *pitchRate, float *yawRate)
{
  const float in[6] = {rollActual, pitchActual, yawActual, rollDesired, pitchDesired, yawDesired};
  float out[3];
  cfrl_host_api.att_correct(in, out);
  *rollRate = out[0];
  *pitchRate = out[1];
  *yawRate = out[2];
}

void attitudeControllerCorrectRatePID(float rollRateActual, float pitchRateActual, float yawRateActual,
                                      float rollRateDesired, float pitchRateDesired, float yawRateDesired)
{
  const float in[6] = {rollRateActual, pitchRateActual, yawRateActual, rollRateDesired,
                       pitchRateDesired, yawRateDesired};
  cfrl_host_api.rate_correct(in);
}

void attitudeControllerGetActuatorOutput(int16_t *roll, int16_t *pitch, int16_t *yaw)
{
  int16_t out[3];
  cfrl_host_api.actuator(out);
  *roll = out[0];
  *pitch = out[1];
  *yaw = out[2];
}

float attitudeControllerGetYawMaxDelta(void) { return cfrl_host_api.yaw_max_delta(); }

bool crtpIsConnected(void) { return cfrl_host_api.link_up() != 0; }

int crtpCommanderHighLevelLand(const float absoluteHeight_m, const float duration_s)
{
  return cfrl_host_api.land(absoluteHeight_m, duration_s);
}

void controllerPidInit(void) {}

bool controllerPidTest(void) { return true; }

/* the twin's PID flies this tick's setpoint on its estimate: the same values the structs
 * were filled from, so they are not read back here */
void controllerPid(control_t *control, const setpoint_t *setpoint, const sensorData_t *sensors,
                   const state_t *state, const stabilizerStep_t stabilizerStep)
{
  float out[4];
  (void)setpoint;
  (void)sensors;
  (void)state;
  cfrl_host_api.pid(stabilizerStep, out);
  control->controlMode = controlModeLegacy;
  control->thrust = out[0];
  control->roll = (int16_t)out[1];
  control->pitch = (int16_t)out[2];
  control->yaw = (int16_t)out[3];
}
"""
