"""The parameter and log variables the simulated Crazyflie 2.1 serves, as the firmware has them.

Programs written for real drones (cflib's examples, cfclient) read parameters and logs beyond
the ones cfrl uses, so the tables list the firmware's groups of a CF2.1 build with the Flow v2
and Lighthouse decks compiled in: names, C types, flags and the firmware defaults.  Which of
them the simulation drives (the controller gains, the estimator, the battery, the supervisor…)
is decided in :mod:`cfrl.firmware.firmware`; the others hold what is written to them, as a
parameter of a subsystem the simulation does not model (LED ring, sound) would on a drone
without that hardware.  A value a deck driver's init sets holds its C initialiser, as no such
deck is attached: ``ring.neffect`` is 0 (ledring12.c:145, set at :1102 only when the LED-ring
deck is found).  Entries behind a Kconfig option a default cf2 build leaves off are absent:
``sensfusion6.beta`` (Madgwick only, sensfusion6.c:370-371; the default IMU algorithm is
Mahony, Kconfig:152-154) and ``motor.m1_rpm``…``m4_rpm`` (bidirectional DSHOT only,
motors.c:1079-1096; the default ESC protocol is OneShot125, src/modules/src/Kconfig:136-138).

Parameter lines: ``group.name  type  flags  default`` with flags ``p`` persistent, ``r``
read-only, ``c`` core, ``-`` none; default ``*``: the controller's own default, whose one
source is the controller's module — :data:`cfrl.control.gains.FIRMWARE_DEFAULTS` for the
Mellinger's ``ctrlMel.*``, :class:`cfrl.control.lee.LeeParams` for the Lee's ``ctrlLee.*``,
:class:`cfrl.control.brescianini.BrescianiniParams` for the Brescianini's ``ctrlAtt.*``,
:class:`cfrl.control.pid_params.PidParams` for the PID's
``pid_attitude.*``, ``pid_rate.*``, ``velCtlPid.*`` and ``posCtlPid.*`` (whose C types the
lines must state as the PID module has them: a test checks) — or the build's own, for
``firmware.revision0/1`` (the release's commit, :func:`cfrl.firmware.version.revision_words`).
Log lines: ``group.name  type``.  Types: u8 u16 u32 i8 i16 i32 float (and fp16 as a fetch type only).
"""

from __future__ import annotations

from dataclasses import dataclass

from cfrl.control.brescianini import DEFAULT_PARAMS as BRESCIANINI_DEFAULT_PARAMS
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.lee import LEE_DEFAULT_PARAMS
from cfrl.control.pid_params import PARAM_TABLE as PID_PARAMS
from cfrl.control.pid_params import PidParams, get_param
from cfrl.firmware.cvalues import (
    BY_SHORT_NAME,
    LOG_CODE_OF,
    PARAM_CODE_OF,
    PARAM_CORE,
    PARAM_EXTENDED,
    PARAM_RONLY,
    CType,
)
from cfrl.firmware.toc import TocEntry
from cfrl.firmware.version import revision_words

PARAMS = """
cpu.flash                 u16   rc  1024
cpu.id0                   u32   rc  1128682067
cpu.id1                   u32   rc  1279870547
cpu.id2                   u32   rc  808464432
system.selftestPassed     i8    rc  1
system.assertInfo         u8    -   0
system.testLogParam       u8    -   0
system.doAssert           u8    -   0
system.taskDump           u8    c   0
system.highlight          u8    c   0
system.storageStats       u8    -   0
system.storageReformat    u8    -   0
firmware.revision0        u32   rc  *
firmware.revision1        u16   rc  *
firmware.modified         u8    rc  0
pm.lowVoltage             float pc  3.2
pm.criticalLowVoltage     float pc  3.0
led.bitmask               u8    -   0
motorPowerSet.enable      u8    c   0
motorPowerSet.m1          u16   c   0
motorPowerSet.m2          u16   c   0
motorPowerSet.m3          u16   c   0
motorPowerSet.m4          u16   c   0
imu_sensors.BMP3XX        u8    r   1
imu_sensors.imuPhi        float p   0
imu_sensors.imuTheta      float p   0
imu_sensors.imuPsi        float p   0
syslink.probe             u8    -   0
usec.reset                u8    -   0
deck.bcFlow2              u8    rc  0
deck.bcLighthouse4        u8    rc  0
deck.bcLedRing            u8    rc  0
deck.bcMultiranger        u8    rc  0
deck.bcZRanger2           u8    rc  0
deck.bcUSD                u8    rc  0
deck.bcAI                 u8    rc  0
deck.bcFlow               u8    rc  0
deck.bcZRanger            u8    rc  0
deck.bcLoco               u8    rc  0
deck.bcDWM1000            u8    rc  0
deck.bcActiveMarker       u8    rc  0
deck.bcBuzzer             u8    rc  0
deck.bcOA                 u8    r   0
deck.bcColorLedBot        u8    rc  0
deck.bcColorLedTop        u8    rc  0
deck.bcCam                u8    rc  0
deck.bcCamLink            u8    r   0
motion.disable            u8    -   0
motion.adaptive           u8    -   0
motion.flowStdFixed       float pc  2.0
ring.effect               u8    pc  6
ring.neffect              u32   rc  0
ring.solidRed             u8    c   20
ring.solidGreen           u8    c   20
ring.solidBlue            u8    c   20
ring.headlightEnable      u8    c   0
ring.emptyCharge          float c   3.1
ring.fullCharge           float c   4.2
ring.fadeColor            u32   c   0
ring.fadeTime             float c   0.5
commander.enHighLevel     u8    c   0
pid_attitude.roll_kp      float p   *
pid_attitude.roll_ki      float p   *
pid_attitude.roll_kd      float p   *
pid_attitude.roll_kff     float p   *
pid_attitude.pitch_kp     float p   *
pid_attitude.pitch_ki     float p   *
pid_attitude.pitch_kd     float p   *
pid_attitude.pitch_kff    float p   *
pid_attitude.yaw_kp       float p   *
pid_attitude.yaw_ki       float p   *
pid_attitude.yaw_kd       float p   *
pid_attitude.yaw_kff      float p   *
pid_attitude.yawMaxDelta  float p   *
pid_attitude.attFiltEn    i8    p   *
pid_attitude.attFiltCut   float p   *
pid_rate.roll_kp          float p   *
pid_rate.roll_ki          float p   *
pid_rate.roll_kd          float p   *
pid_rate.roll_kff         float p   *
pid_rate.pitch_kp         float p   *
pid_rate.pitch_ki         float p   *
pid_rate.pitch_kd         float p   *
pid_rate.pitch_kff        float p   *
pid_rate.yaw_kp           float p   *
pid_rate.yaw_ki           float p   *
pid_rate.yaw_kd           float p   *
pid_rate.yaw_kff          float p   *
pid_rate.rateFiltEn       i8    p   *
pid_rate.omxFiltCut       float p   *
pid_rate.omyFiltCut       float p   *
pid_rate.omzFiltCut       float p   *
ctrlMel.kp_xy             float pc  *
ctrlMel.kd_xy             float pc  *
ctrlMel.ki_xy             float pc  *
ctrlMel.i_range_xy        float p   *
ctrlMel.kp_z              float pc  *
ctrlMel.kd_z              float pc  *
ctrlMel.ki_z              float pc  *
ctrlMel.i_range_z         float p   *
ctrlMel.mass              float pc  *
ctrlMel.massThrust        float pc  *
ctrlMel.kR_xy             float pc  *
ctrlMel.kR_z              float pc  *
ctrlMel.kw_xy             float pc  *
ctrlMel.kw_z              float pc  *
ctrlMel.ki_m_xy           float pc  *
ctrlMel.ki_m_z            float pc  *
ctrlMel.kd_omega_rp       float pc  *
ctrlMel.i_range_m_xy      float p   *
ctrlMel.i_range_m_z       float p   *
ctrlLee.KR_x              float -   *
ctrlLee.KR_y              float -   *
ctrlLee.KR_z              float -   *
ctrlLee.KI_x              float -   *
ctrlLee.KI_y              float -   *
ctrlLee.KI_z              float -   *
ctrlLee.Kw_x              float -   *
ctrlLee.Kw_y              float -   *
ctrlLee.Kw_z              float -   *
ctrlLee.J_x               float -   *
ctrlLee.J_y               float -   *
ctrlLee.J_z               float -   *
ctrlLee.Kpos_Px           float -   *
ctrlLee.Kpos_Py           float -   *
ctrlLee.Kpos_Pz           float -   *
ctrlLee.Kpos_P_limit      float -   *
ctrlLee.Kpos_Dx           float -   *
ctrlLee.Kpos_Dy           float -   *
ctrlLee.Kpos_Dz           float -   *
ctrlLee.Kpos_D_limit      float -   *
ctrlLee.Kpos_Ix           float -   *
ctrlLee.Kpos_Iy           float -   *
ctrlLee.Kpos_Iz           float -   *
ctrlLee.Kpos_I_limit      float -   *
ctrlLee.mass              float -   *
ctrlAtt.tau_xy            float -   *
ctrlAtt.zeta_xy           float -   *
ctrlAtt.tau_z             float -   *
ctrlAtt.zeta_z            float -   *
ctrlAtt.tau_rp            float -   *
ctrlAtt.mixing_factor     float -   *
ctrlAtt.coll_fairness     float -   *
velCtlPid.vxKp            float p   *
velCtlPid.vxKi            float p   *
velCtlPid.vxKd            float p   *
velCtlPid.vxKFF           float p   *
velCtlPid.vyKp            float p   *
velCtlPid.vyKi            float p   *
velCtlPid.vyKd            float p   *
velCtlPid.vyKFF           float p   *
velCtlPid.vzKp            float p   *
velCtlPid.vzKi            float p   *
velCtlPid.vzKd            float p   *
velCtlPid.vzKFF           float p   *
posCtlPid.xKp             float p   *
posCtlPid.xKi             float p   *
posCtlPid.xKd             float p   *
posCtlPid.xKff            float p   *
posCtlPid.yKp             float p   *
posCtlPid.yKi             float p   *
posCtlPid.yKd             float p   *
posCtlPid.yKff            float p   *
posCtlPid.zKp             float p   *
posCtlPid.zKi             float p   *
posCtlPid.zKd             float p   *
posCtlPid.zKff            float p   *
posCtlPid.thrustBase      u16   p   *
posCtlPid.thrustMin       u16   p   *
posCtlPid.rLimit          float p   *
posCtlPid.pLimit          float p   *
posCtlPid.xVelMax         float p   *
posCtlPid.yVelMax         float p   *
posCtlPid.zVelMax         float p   *
cppm.rateRoll             float p   720.0
cppm.ratePitch            float p   720.0
cppm.angPitch             float p   50.0
cppm.angRoll              float p   50.0
cppm.rateYaw              float p   400.0
hlCommander.vtoff         float c   0.5
hlCommander.vland         float c   0.5
hlCommander.groupmask     u8    c   0
flightmode.althold        u8    c   0
flightmode.poshold        u8    c   0
flightmode.posSet         u8    c   0
flightmode.yawMode        u8    -   2
flightmode.stabModeRoll   u8    c   1
flightmode.stabModePitch  u8    c   1
flightmode.stabModeYaw    u8    c   0
locSrv.enRangeStreamFP32  u8    c   0
locSrv.enLhAngleStream    u8    c   0
locSrv.enLhMtchStm        u8    c   0
locSrv.maxTimeLhMtchStm   u8    c   25
locSrv.minBsLhMtchStm     u8    c   2
locSrv.extPosStdDev       float c   0.01
locSrv.extQuatStdDev      float c   0.0045
crtpsrv.echoDelay         u16   -   0
kalman.resetEstimation    u8    c   0
kalman.robustTdoa         u8    c   0
kalman.robustTwr          u8    c   0
kalman.pNAcc_xy           float pc  0.5
kalman.pNAcc_z            float pc  1.0
kalman.pNVel              float pc  0.0
kalman.pNPos              float pc  0.0
kalman.pNAtt              float pc  0.0
kalman.mNBaro             float pc  2.0
kalman.mNGyro_rollpitch   float pc  0.1
kalman.mNGyro_yaw         float pc  0.1
kalman.initialX           float c   0.0
kalman.initialY           float c   0.0
kalman.initialZ           float c   0.0
kalman.initialYaw         float c   0.0
kalman.dragB_x            float pc  0.0
kalman.dragB_y            float pc  0.0
kalman.dragB_z            float pc  0.0
kalman.cop_x              float pc  0.0
kalman.cop_y              float pc  0.0
kalman.cop_z              float pc  0.0
kalman.maxPos             float c   100.0
kalman.maxVel             float c   10.0
posEstAlt.estAlphaAsl     float pc  0.9
posEstAlt.estAlphaZr      float pc  0.9
posEstAlt.velFactor       float p   1.0
posEstAlt.velZAlpha       float p   0.995
posEstAlt.vAccDeadband    float pc  0.04
health.startPropTest      u8    c   0
health.startBatTest       u8    c   0
health.propTestThreshold  float pc  0.0
health.propTestThresholdL float pc  0.01
health.propTestPWMRatio   u16   pc  0
health.batTestPWMRatio    u16   pc  0
flowdeck.flowdeckPos_x    float pc  0.0
flowdeck.flowdeckPos_y    float pc  0.0
flowdeck.flowdeckPos_z    float pc  0.0
lighthouse.method         u8    c   1
lighthouse.bsCalibReset   u8    c   0
lighthouse.systemType     u8    c   2
lighthouse.bsAvailable    u16   rc  0
lighthouse.sweepStd       float c   0.0004
lighthouse.sweepStd2      float c   0.001
lighthouse.fwdToEstimator u8    c   1
lighthouse.lh2maxRate     u16   -   50
lighthouse.enLhRawStream  u8    -   0
powerDist.idleThrust      u32   pc  0
sensfusion6.kp            float pc  0.8
sensfusion6.ki            float pc  0.002
sensfusion6.baseZacc      float -   1.0
sound.effect              u8    pc  0
sound.neffect             u32   rc  14
sound.freq                u16   c   4000
stabilizer.estimator      u8    c   0
stabilizer.controller     u8    c   0
stabilizer.stop           u8    c   0
supervisor.infdmp         u8    -   0
supervisor.prefltTimeout  u16   p   30000
supervisor.landedTimeout  u16   p   3000
supervisor.tmblChckEn     u8    p   1
supervisor.spinupTimeout  u16   p   2000
supervisor.crashDetectGs  float p   0.0
"""

LOGS = """
acc.x float
acc.y float
acc.z float
gyro.x float
gyro.y float
gyro.z float
gyro.xRaw i16
gyro.yRaw i16
gyro.zRaw i16
mag.x float
mag.y float
mag.z float
baro.asl float
baro.temp float
baro.pressure float
stateEstimate.x float
stateEstimate.y float
stateEstimate.z float
stateEstimate.vx float
stateEstimate.vy float
stateEstimate.vz float
stateEstimate.ax float
stateEstimate.ay float
stateEstimate.az float
stateEstimate.roll float
stateEstimate.pitch float
stateEstimate.yaw float
stateEstimate.qx float
stateEstimate.qy float
stateEstimate.qz float
stateEstimate.qw float
stateEstimateZ.x i16
stateEstimateZ.y i16
stateEstimateZ.z i16
stateEstimateZ.vx i16
stateEstimateZ.vy i16
stateEstimateZ.vz i16
stateEstimateZ.ax i16
stateEstimateZ.ay i16
stateEstimateZ.az i16
stateEstimateZ.rateRoll i16
stateEstimateZ.ratePitch i16
stateEstimateZ.rateYaw i16
stabilizer.roll float
stabilizer.pitch float
stabilizer.yaw float
stabilizer.thrust float
stabilizer.intToOut u32
stabilizer.rtStab float
ctrltarget.x float
ctrltarget.y float
ctrltarget.z float
ctrltarget.vx float
ctrltarget.vy float
ctrltarget.vz float
ctrltarget.ax float
ctrltarget.ay float
ctrltarget.az float
ctrltarget.roll float
ctrltarget.pitch float
ctrltarget.yaw float
ctrltarget.thrust float
ctrltarget.mode_x u8
ctrltarget.mode_y u8
ctrltarget.mode_z u8
ctrltarget.mode_roll u8
ctrltarget.mode_pitch u8
ctrltarget.mode_yaw u8
ctrltarget.mode_quat u8
posCtl.targetVX float
posCtl.targetVY float
posCtl.targetVZ float
posCtl.targetX float
posCtl.targetY float
posCtl.targetZ float
ctrlMel.cmd_thrust float
ctrlMel.cmd_roll float
ctrlMel.cmd_pitch float
ctrlMel.cmd_yaw float
ctrlMel.r_roll float
ctrlMel.r_pitch float
ctrlMel.r_yaw float
ctrlMel.accelz float
ctrlMel.i_err_x float
ctrlMel.i_err_y float
ctrlMel.i_err_z float
ctrlMel.zdx float
ctrlMel.zdy float
ctrlMel.zdz float
ctrlLee.KR_x float
ctrlLee.KR_y float
ctrlLee.KR_z float
ctrlLee.Kw_x float
ctrlLee.Kw_y float
ctrlLee.Kw_z float
ctrlLee.Kpos_Px float
ctrlLee.Kpos_Py float
ctrlLee.Kpos_Pz float
ctrlLee.Kpos_Dx float
ctrlLee.Kpos_Dy float
ctrlLee.Kpos_Dz float
ctrlLee.thrustSi float
ctrlLee.torquex float
ctrlLee.torquey float
ctrlLee.torquez float
ctrlLee.rpyx float
ctrlLee.rpyy float
ctrlLee.rpyz float
ctrlLee.rpydx float
ctrlLee.rpydy float
ctrlLee.rpydz float
ctrlLee.error_posx float
ctrlLee.error_posy float
ctrlLee.error_posz float
ctrlLee.error_velx float
ctrlLee.error_vely float
ctrlLee.error_velz float
ctrlLee.omegax float
ctrlLee.omegay float
ctrlLee.omegaz float
ctrlLee.omegarx float
ctrlLee.omegary float
ctrlLee.omegarz float
controller.cmd_thrust float
controller.cmd_roll float
controller.cmd_pitch float
controller.cmd_yaw float
controller.r_roll float
controller.r_pitch float
controller.r_yaw float
controller.accelz float
controller.actuatorThrust float
controller.roll float
controller.pitch float
controller.yaw float
controller.rollRate float
controller.pitchRate float
controller.yawRate float
motor.m1 u16
motor.m2 u16
motor.m3 u16
motor.m4 u16
motor.m1req i32
motor.m2req i32
motor.m3req i32
motor.m4req i32
pm.vbat float
pm.vbatMV u16
pm.extVbat float
pm.extVbatMV u16
pm.extCurr float
pm.chargeCurrent float
pm.state i8
pm.batteryLevel u8
kalman.stateX float
kalman.stateY float
kalman.stateZ float
kalman.statePX float
kalman.statePY float
kalman.statePZ float
kalman.stateD0 float
kalman.stateD1 float
kalman.stateD2 float
kalman.varX float
kalman.varY float
kalman.varZ float
kalman.varPX float
kalman.varPY float
kalman.varPZ float
kalman.varD0 float
kalman.varD1 float
kalman.varD2 float
kalman.q0 float
kalman.q1 float
kalman.q2 float
kalman.q3 float
kalman.rtUpdate float
kalman.rtPred float
kalman.rtFinal float
range.zrange u16
motion.motion u8
motion.deltaX i16
motion.deltaY i16
motion.shutter u16
motion.squal u8
motion.std float
lighthouse.x float
lighthouse.y float
lighthouse.z float
lighthouse.status u8
lighthouse.bsActive u16
lighthouse.bsAvailable u16
lighthouse.bsReceive u16
lighthouse.bsCalUd u16
lighthouse.bsCalCon u16
lighthouse.bsGeoVal u16
lighthouse.bsCalVal u16
lighthouse.comSync u8
lighthouse.delta float
locSrv.x float
locSrv.y float
locSrv.z float
locSrv.qx float
locSrv.qy float
locSrv.qz float
locSrv.qw float
supervisor.info u16
supervisor.accNorm float
sys.canfly u8
sys.isFlying u8
sys.isTumbled u8
radio.rssi u8
radio.isConnected u8
crtp.rxRate u16
crtp.txRate u16
pid_attitude.roll_outP float
pid_attitude.roll_outI float
pid_attitude.roll_outD float
pid_attitude.roll_outFF float
pid_attitude.pitch_outP float
pid_attitude.pitch_outI float
pid_attitude.pitch_outD float
pid_attitude.pitch_outFF float
pid_attitude.yaw_outP float
pid_attitude.yaw_outI float
pid_attitude.yaw_outD float
pid_attitude.yaw_outFF float
pid_rate.roll_outP float
pid_rate.roll_outI float
pid_rate.roll_outD float
pid_rate.roll_outFF float
pid_rate.pitch_outP float
pid_rate.pitch_outI float
pid_rate.pitch_outD float
pid_rate.pitch_outFF float
pid_rate.yaw_outP float
pid_rate.yaw_outI float
pid_rate.yaw_outD float
pid_rate.yaw_outFF float
health.motorVarXM1 float
health.motorVarYM1 float
health.motorVarXM2 float
health.motorVarYM2 float
health.motorVarXM3 float
health.motorVarYM3 float
health.motorVarXM4 float
health.motorVarYM4 float
health.motorPass u8
health.batterySag float
health.batteryPass u8
health.motorTestCount u16
simTruth.x float
simTruth.y float
simTruth.z float
simTruth.vx float
simTruth.vy float
simTruth.vz float
simTruth.yaw float
"""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of the table: its TOC entry, firmware default and flags."""

    entry: TocEntry
    default: float | int
    persistent: bool
    readonly: bool


def _split(name: str) -> tuple[str, str]:
    group, _, short = name.partition(".")
    if not group or not short:
        raise ValueError(f"catalog name {name!r} is not group.name")
    return group, short


_REVISION0, _REVISION1 = revision_words()
_STAR_DEFAULTS: dict[str, float | int] = {
    **FIRMWARE_DEFAULTS.to_params(),
    **{n: get_param(PidParams(), n) for n in PID_PARAMS},
    **LEE_DEFAULT_PARAMS,
    **BRESCIANINI_DEFAULT_PARAMS,
    "firmware.revision0": _REVISION0,
    "firmware.revision1": _REVISION1,
}


def param_specs(overrides: dict[str, tuple[CType, float | int]] | None = None) -> list[ParamSpec]:
    """The parameter table in TOC order.

    ``overrides`` maps ``group.name`` to (type, default) for parameters another module owns
    (the PID controller's tables), replacing the catalog's type and default.
    """
    overrides = overrides or {}
    specs = []
    for line in PARAMS.strip().splitlines():
        name, short_type, flags, default = line.split()
        ctype = BY_SHORT_NAME[short_type]
        if default == "*":
            value: float | int = _STAR_DEFAULTS[name]
        else:
            value = float(default) if ctype.is_float else int(default)
        if name in overrides:
            ctype, value = overrides[name]
        group, short = _split(name)
        persistent, readonly = "p" in flags, "r" in flags
        type_byte = PARAM_CODE_OF[ctype.name]
        type_byte |= (PARAM_EXTENDED if persistent else 0) | (PARAM_RONLY if readonly else 0)
        type_byte |= PARAM_CORE if "c" in flags else 0
        specs.append(ParamSpec(TocEntry(group, short, ctype, type_byte), ctype.convert(value),
                               persistent, readonly))
    return specs


def log_entries() -> list[TocEntry]:
    """The log table in TOC order."""
    entries = []
    for line in LOGS.strip().splitlines():
        name, short_type = line.split()
        ctype = BY_SHORT_NAME[short_type]
        group, short = _split(name)
        entries.append(TocEntry(group, short, ctype, LOG_CODE_OF[ctype.name]))
    return entries
