params:
  ctrlMel.i_range_m_xy:
    default_value: 1.0
    is_stored: true
    stored_value: 1.0
  ctrlMel.i_range_m_z:
    default_value: 1500.0
    is_stored: true
    stored_value: 1500.0
  ctrlMel.i_range_xy:
    default_value: 2.0
    is_stored: true
    stored_value: 2.0
  ctrlMel.i_range_z:
    default_value: 0.4
    is_stored: true
    stored_value: 0.4
  ctrlMel.kR_xy:
    default_value: 70000.0
    is_stored: true
    stored_value: 80852.34066006797
  ctrlMel.kR_z:
    default_value: 60000.0
    is_stored: true
    stored_value: 114286.41762205338
  ctrlMel.kd_omega_rp:
    default_value: 200.0
    is_stored: true
    stored_value: 200.0
  ctrlMel.kd_xy:
    default_value: 0.2
    is_stored: true
    stored_value: 0.35238930596142154
  ctrlMel.kd_z:
    default_value: 0.4
    is_stored: true
    stored_value: 0.5654761981472565
  ctrlMel.ki_m_xy:
    default_value: 0.0
    is_stored: true
    stored_value: 0.0
  ctrlMel.ki_m_z:
    default_value: 500.0
    is_stored: true
    stored_value: 500.0
  ctrlMel.ki_xy:
    default_value: 0.05
    is_stored: true
    stored_value: 0.05
  ctrlMel.ki_z:
    default_value: 0.05
    is_stored: true
    stored_value: 0.05
  ctrlMel.kp_xy:
    default_value: 0.4
    is_stored: true
    stored_value: 0.5987734567969968
  ctrlMel.kp_z:
    default_value: 1.25
    is_stored: true
    stored_value: 2.498151020867775
  ctrlMel.kw_xy:
    default_value: 20000.0
    is_stored: true
    stored_value: 42764.42402086121
  ctrlMel.kw_z:
    default_value: 12000.0
    is_stored: true
    stored_value: 32565.019007495095
  ctrlMel.mass:
    default_value: 0.029
    is_stored: true
    stored_value: 0.029
  ctrlMel.massThrust:
    default_value: 132000.0
    is_stored: true
    stored_value: 132000.0
type: persistent_param_state
version: '1'
