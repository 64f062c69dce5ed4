## fdi-monitor configuration: every key, commented out, at its default.
## Copy to /etc/fdi-monitor/fdi-monitor.yaml and uncomment what you change.
## Precedence: command-line flags, then FDI_<SECTION>_<KEY> environment variables
## (e.g. FDI_DECISION_WARNING_SEVERITY=0.06), then this file, then the defaults.
## Lines starting with "##" are notes; lines starting with "# " are keys.

# link:
##  udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT,
##  /dev/ttyACM0,921600 (serial, with baud), or a recorded .bin/.tlog file (replayed)
#   url: ""
##  baud of a serial device whose url gives none
#   baud: 57600
##  our component id (MAV_COMP_ID_ONBOARD_COMPUTER); the system id follows the vehicle's
#   component_id: 191
#   heartbeat_hz: 1.0
##  rate asked for each stream with SET_MESSAGE_INTERVAL (0: never ask)
#   request_rate_hz: 10.0
##  no message from the vehicle for this long (wall clock): link lost, UNKNOWN
#   link_timeout_s: 3.0
##  a stream older than this (vehicle time) makes the inputs stale: UNKNOWN
#   stale_s: 1.0
#   queue_size: 2048
##  MAVLink 2 signing key: a file holding 32 bytes (raw, hex or base64); "": unsigned
#   signing_key_file: ""
##  the vehicle's system id (SYSID_THISMAV); 0: the first autopilot heard. Set it where other
##  vehicles or a second autopilot share the link: their heartbeats are then never followed
#   system_id: 0

# model:
##  an .onnx model; "": the shipped model that fits the stream (frame and rotor channel kind)
#   path: ""
##  folder of shipped models; "": models/ of the source checkout the package runs from
##  (for a non-editable install, set it, e.g. /opt/fdi-monitor/models); models/experimental
##  holds the realistic hexa-X motor-output pair and the pairs for hexa-plus, octa-X and
##  octa-quad-X
#   models_dir: ""
##  airframe calibration from `fdi-monitor calibrate`; "": none
#   calibration: ""
##  the model for after the in-flight baseline is learnt (in_flight_baseline below);
##  "": the shipped one that fits (none when path is set)
#   in_flight_path: ""
##  the model for several damaged rotors, run beside the vehicle's model: its estimates are
##  published where it reads two or more rotors damaged; "": the shipped one that fits (none
##  when path is set); "off": none
#   several_path: ""
##  the models for a flight noisier than the vehicle's model was trained on (its card's noise
##  domain, plausibility.noise_margin: the shipped hexa-X models, trained on the quiet simulator,
##  hand a real vehicle's flight to them once its body rates show it); "": the project's
##  models/realistic, the realistic hexa-X ESC-rpm network (none when path is set); a flight no
##  model of the folder serves, or with "off", reads UNKNOWN; models/experimental also holds
##  the realistic motor-output pair, which names almost no damage
#   noisy_models_dir: ""
##  run the model on every Nth new state
#   stride: 1

# decision:
##  severities as fractions of blade span (0.05 = 5 %)
#   warning_severity: 0.05
#   critical_severity: 0.15
#   hysteresis: 0.02
#   warning_min_s: 2.0
#   critical_min_s: 2.0
#   clear_min_s: 5.0
##  the published severity: the model's estimates averaged over this many seconds (0: the latest)
#   smooth_s: 1.0
##  a model card's own levels (alert_levels: warning_severity, smooth_s, chosen on its validation
##  flights by training.alertlevels) replace those above; false: the values above throughout
#   from_model: true

# in_flight_baseline:
##  learn each flight's healthy rotor shares in the air (its CG and trim) and judge the rest of the
##  flight calibrated by them (docs/evaluation.md, Design notes): for every vehicle. On a vehicle
##  with ESC RPM whose healthy flights raise alerts (propellers and motors less alike than the
##  simulator's), true with model.several_path: off and a store below: docs/realism.md, "ESC RPM
##  with the in-flight baseline"
#   enabled: false
##  for a vehicle judged from its motor outputs (no ESC RPM), whatever `enabled` says
#   motor_outputs: true
##  steady states (at the model's rate) to learn from
#   steady_states: 30
##  learning stops if any rotor reads this much before it is learnt, read against a reference
##  (the calibration, or the stored baselines of the vehicle's earlier flights)
#   max_severity: 0.03
##  the same without a reference (the estimate then reads the vehicle's own healthy spread)
#   unreferenced_max_severity: 0.15
##  a file keeping the baselines of this vehicle's last 10 flights: their median is the reference
##  of its next flights when there is no calibration ("": none)
#   store: ""
##  then the steady states learnt partial_margin_s before are the baseline if at least this many
##  (0: the flight is judged without one)
#   partial_min_states: 20
#   partial_margin_s: 3.0

# plausibility:
##  per-channel input checks: an implausible input makes the state UNKNOWN with the reason
##  (docs/reliability.md); false: only missing and stale inputs do
#   enabled: true
##  a rotor channel / the body rates unchanged this long while flying is frozen (real logs:
##  longest unchanged motor output 3.1 s; no body rate repeats exactly)
#   frozen_rotor_s: 5.0
#   frozen_rates_s: 1.0
##  changes up to these count as unchanged
#   quantum_rpm: 0.5
#   quantum_pwm_us: 0.5
#   quantum_rad_s: 0.0
##  an ESC below stopped_rpm for stopped_s while the other rotors spin
#   stopped_rpm: 500.0
#   stopped_s: 0.5
##  motor outputs may leave MOT_PWM_MIN..MOT_PWM_MAX by this much
#   pwm_margin_us: 25.0
##  rpm ceiling; with the motor KV (rpm per volt, 0: unknown) KV x battery voltage x kv_margin
#   rpm_max: 60000.0
#   kv_rpm_per_v: 0.0
#   kv_margin: 1.1
##  the mean rotor channel in flight beyond the model's offset +- domain_z scales for domain_s
#   domain_z: 5.0
#   domain_s: 1.0
##  a fault holds this long after it ends (0: one window span)
#   hold_s: 0.0
##  a window whose rotor channel is noisier than noise_margin x the most of the model's training
##  windows (its card's rotor_noise) is out of its domain, and the rest of the flight once its
##  windows have been so for noise_s; so is a flight whose body rates (the median over its
##  windows, once they span noise_s) are noisier than noise_margin x its noisiest training
##  flight's (rate_noise), which model.noisy_models_dir then judges (monitor.model.noise); 0: no
##  such check
#   noise_margin: 2.0
#   noise_s: 10.0

# failure:
##  motor/ESC failure rules (monitor.model.failure; docs/multi-fault.md): outputs as fractions of
##  MOT_PWM_MIN..MOT_PWM_MAX; false: no "FDI: motor N failed". Read at start (a reload names
##  a change as needing a restart)
#   enabled: true
##  flying: the mean output above this fraction for flying_s; landed: at or below it for
##  flying_s (a shorter dip in flight is still flight), or disarmed
#   flying_min: 0.25
#   flying_s: 1.0
##  dead (ESC rpm): below rpm_collapse_ratio of the others' median for confirm_samples, back
##  above rpm_recover_ratio
#   rpm_collapse_ratio: 0.35
#   rpm_recover_ratio: 0.6
#   confirm_samples: 2
##  dead, stopped (ESC rpm, any output): under rpm_stop_ratio of the least rpm the motor read this
##  flight at no higher an output (stop_support readings; that least at least stop_idle_share of
##  its top rpm: an idle speed), or under rpm_stopped_ratio of the others' median at
##  MOT_SPIN_MIN + 0.1 or more, for confirm_samples
#   rpm_stop_ratio: 0.35
#   stop_support: 3
#   stop_idle_share: 0.15
#   rpm_stopped_ratio: 0.1
##  forced/cut (outputs): an output below cut_fraction of MOT_SPIN_MIN while flying
#   cut_fraction: 0.5
##  held: an output unchanged for held_samples while another moves by held_others_move
#   held_samples: 5
#   held_others_move: 0.04
##  dead (outputs): a moment demand of demand_min along one motor's mixer factors (cosine
##  demand_cos) on demand_samples of the last demand_window samples (the last one of them),
##  with that motor's output demand_own_min above the others' median, its far side
##  demand_far_min below it, and (unless that output is at MOT_SPIN_MAX) the outputs' mean not
##  demand_fall_max below its mean 1-3 s before
#   demand_min: 0.3
#   demand_cos: 0.9
#   demand_samples: 3
#   demand_window: 4
#   demand_fall_max: 0.08
#   demand_own_min: 0.15
#   demand_far_min: 0.15
##  or, on the octa frames, a lower demand of demand_low_min (cosine demand_low_cos) for
##  demand_low_samples, that motor's output under MOT_SPIN_MAX
#   demand_low_min: 0.22
#   demand_low_cos: 0.95
#   demand_low_samples: 6
##  or, on any frame, a demand of demand_low_min aimed as above, with the outputs' mean risen
##  demand_rise above its mean 1-3 s before (the loop making up a lost motor's thrust)
#   demand_rise: 0.04
##  stuck (outputs): an output within pinned_margin of MOT_SPIN_MIN or MOT_SPIN_MAX for
##  pinned_samples while the others' median is mid-range
#   pinned_samples: 15
#   pinned_margin: 0.01
##  or, on the six-motor frames, the outputs' roll/pitch/yaw demand following the collective
##  along one motor's mixer column over collective_samples (the collective's sd at least
##  collective_std; slope x sqrt(r^2) at least collective_min; its roll/pitch part at least
##  collective_rp_share of it, aimed at the motor at cosine collective_cos) for
##  collective_confirm samples in a row, no stall asked of that motor in those samples
#   collective_samples: 100
#   collective_std: 0.03
#   collective_min: 0.25
#   collective_rp_share: 0.4
#   collective_cos: 0.8
#   collective_confirm: 10
##  stuck: over stuck_samples ESC samples (averaged in blocks of stuck_block), the slope of the
##  motor's log rpm on its output below stuck_slope_ratio of the other motors' (at least
##  stuck_min_slope), its output varying by stuck_output_std, its log rpm spread below
##  stuck_flat_ratio of the others', for stuck_confirm samples in a row
#   stuck_samples: 40
#   stuck_block: 5
#   stuck_output_std: 0.01
#   stuck_slope_ratio: 0.1
#   stuck_min_slope: 0.2
#   stuck_flat_ratio: 0.3
#   stuck_confirm: 10
##  intermittent: the rpm collapsing and coming back twice within this window; from the outputs,
##  a dead motor's demand gone (every output within recover_spread of their median for
##  recover_samples, the vehicle's trim taken out: each output's median offset from the
##  outputs' median before the failure, learnt from trim_samples of healthy flight at least;
##  on the octa frames the motor's own output within recover_own of the others' median and
##  the demand along it within recover_own of none) and back within it
#   intermittent_window_s: 10.0
#   recover_spread: 0.1
#   recover_samples: 5
#   recover_own: 0.08
#   trim_samples: 50

# output:
##  NAMED_VALUE_FLOAT FDI_R1..FDI_R6, FDI_MAX, FDI_ROTOR
#   named_value_hz: 2.0
##  at most one STATUSTEXT per interval (state changes in between are merged)
#   statustext_min_interval_s: 1.0
##  one JSON line per evaluated state; "": none
#   jsonl: ""

# metrics:
##  Prometheus exporter HOST:PORT (PORT alone binds 127.0.0.1); "": no exporter
#   listen: ""

# replay:
##  recorded logs: "max" (as fast as possible) or a multiple of real time, e.g. "5"
#   speed: "max"

## DEBUG, INFO, WARNING or ERROR
# log_level: "INFO"
