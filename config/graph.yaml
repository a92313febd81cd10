# Node parameters of the in-process graph (`graph`, `shimmy run`), under any namespace (`/**/`);
# command-line -p overrides win.
/**/shimmy_sim:
  ros__parameters:
    model: rigid_caster
    parameter_set: takacs2005_trolley
    publish_rate: 500.0          # Hz
    real_time_factor: 1.0
    publish_clock: true
    initial_caster_angle: 0.0    # rad
/**/shimmy_damper:
  ros__parameters:
    mode: "off"
    torque_limit: 10.0           # N m
    torque_rate_limit: 1000.0    # N m/s
    watchdog_timeout: 0.1        # s
/**/shimmy_monitor:
  ros__parameters:
    estimator.sample_rate_hz: 500.0   # Hz: the sim's publish_rate (the estimator's uniform grid)
