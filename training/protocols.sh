#!/usr/bin/env bash
# The evaluation protocols of docs/evaluation.md and the shipped models, one command each:
#   bash training/protocols.sh data          # generate every data set (data/...)
#   bash training/protocols.sh rpm|pwm|pwm-inflight   # train models/hexa-x-rpm.onnx, ...
#   bash training/protocols.sh shipped       # score the shipped models on held-out flights
#   bash training/protocols.sh a|b|c|d|e|f   # the protocols
#   bash training/protocols.sh real          # the method check on real flights (CrazyPAD, ../shared)
#   bash training/protocols.sh quad-data|quad # the quad-X data (realistic simulator), models/quad-x-pwm*.onnx
#   bash training/protocols.sh quad-healthy  # those models' false alarms on an hour of healthy flight
#   bash training/protocols.sh quad-xl-data  # data/quad-xl, data/quad-valhealthy and data/quad-healthy alone
#   bash training/protocols.sh quad-xl       # the quad-X pair on four times the flights (not shipped)
#   bash training/protocols.sh quad-limits   # the quad-X alert levels against averaging; quad-x-rpm averaged, and with an after-baseline model
#   bash training/protocols.sh hexa-real     # the quad-X recipe for hexa-X: models/realistic/hexa-x-rpm.onnx (noisy hexa-X flights), models/experimental/hexa-x-pwm*.onnx
#   SCALE=2 bash training/protocols.sh hexa-real-xl  # the realistic hexa-X RPM recipe on four times the flights
#   bash training/protocols.sh hexa-plus|octa-x|octa-quad-x|frames  # the quad-X recipe for that frame: models/experimental/FRAME-pwm*.onnx
#   bash training/protocols.sh multi-data    # the data sets of multi and multi-pwm alone
#   bash training/protocols.sh multi         # a hexa-X RPM model for several damaged rotors, shipped beside hexa-x-rpm (docs/multi-fault.md)
#   bash training/protocols.sh multi-pwm     # the same from the motor outputs (not shipped)
#   bash training/protocols.sh shared        # one network for every frame against one per frame (docs/frames.md)
#   bash training/protocols.sh realism       # the shipped hexa-X models on realistic flights (docs/realism.md)
#   bash training/protocols.sh hexa-plus-xl  # the hexa-plus RPM recipe on four times the flights (docs/frames.md)
#   bash training/protocols.sh effects       # which realism effect misleads which shipped hexa-X model (docs/realism.md)
#   bash training/protocols.sh rpm-inflight  # hexa-x-rpm with the in-flight baseline, alone and with hexa-x-rpm-several (docs/realism.md)
#   bash training/protocols.sh noise         # the shipped hexa-X models' noise domain in their cards (monitor.model.noise)
#   bash training/protocols.sh realflights   # docs/real-flights.md, the real vehicles (../shared)
#   bash training/protocols.sh all
# Outputs: data/ (logs), runs/ (checkpoints), reports/ (metrics.json, report.md, plots).
# Sizes are the CPU budget of this project (2 cores): SCALE=2 doubles every data set.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-.venv/bin}
SCALE=${SCALE:-1}
JOBS=${JOBS:-2}
n() { echo $(( $1 * SCALE )); }
GEN="$BIN/fdi-sitl generate --jobs $JOBS --no-progress"
MIX="--duration 60 --mission mix"
FIT="$BIN/fdi-train fit --no-progress"
# Without the in-flight baseline unless a command asks for it (--in-flight-baseline auto or on:
# the last flag wins); the daemon learns one by default for a motor-output model.
EVAL="$BIN/fdi-train evaluate --in-flight-baseline off"
merge() { "$BIN/python" -m training.protocols merge "$@"; }
# The hexa-X data sets of the shipped hexa models come from the simulator without its realism
# effects (--realism-off all: the data those models were trained and tested on, byte for byte);
# the quad-X data from the realistic simulator (gen_realistic), with its idle effect off (a motor
# turned down to MOT_SPIN_MIN keeps its idle speed: it changes 0.01-0.05 % of the motor samples
# of realistic flights, and with it off the data are those the models were trained and
# tested on, byte for byte; the motor-failure figures, where it matters, have it on).
gen() { local out=$1; shift; [ -f "$out/manifest.json" ] || $GEN --realism-off all --out "$out" "$@"; }
gen_realistic() { local out=$1; shift; [ -f "$out/manifest.json" ] || $GEN --realism-off idle --out "$out" "$@"; }
MAIN_PARTS="data/parts/main-calm data/parts/main-light data/parts/main-moderate
  data/parts/main2-calm data/parts/main2-light data/parts/main2-moderate data/parts/healthy-calm
  data/parts/healthy-light data/parts/healthy-moderate data/parts/healthy2-mix"
WIDE_PARTS="data/parts/wide-calm data/parts/wide-light data/parts/wide-moderate"
XL_PARTS="data/parts/xl-calm data/parts/xl-light data/parts/xl-moderate data/parts/xl-healthy"

data_main() {  # one airframe, continuous severities 1-20 %, mid-flight onsets, wind up to moderate
  gen data/parts/main-calm $MIX --flights "$(n 50)" --seed 101 --faults single --onset random --wind calm
  gen data/parts/main-light $MIX --flights "$(n 50)" --seed 102 --faults single --onset random --wind light
  gen data/parts/main-moderate $MIX --flights "$(n 40)" --seed 103 --faults single --onset random --wind moderate
  gen data/parts/main2-calm $MIX --flights "$(n 110)" --seed 111 --faults single --onset random --wind calm
  gen data/parts/main2-light $MIX --flights "$(n 110)" --seed 112 --faults single --onset random --wind light
  gen data/parts/main2-moderate $MIX --flights "$(n 110)" --seed 113 --faults single --onset random --wind moderate
  gen data/parts/healthy-calm $MIX --flights "$(n 10)" --seed 104 --faults none --wind calm
  gen data/parts/healthy-light $MIX --flights "$(n 10)" --seed 105 --faults none --wind light
  gen data/parts/healthy-moderate $MIX --flights "$(n 10)" --seed 106 --faults none --wind moderate
  gen data/parts/healthy2-mix $MIX --flights "$(n 30)" --seed 114 --faults none --wind light
  # shellcheck disable=SC2086
  [ -f data/main/manifest.json ] || merge data/main $MAIN_PARTS
}
data_wide() {  # data/main plus training-only flights with severities up to 28 % (config
  # train_only: the tested range 1-20 % then ends inside the training distribution)
  data_main
  gen data/parts/wide-calm $MIX --flights "$(n 70)" --seed 121 --faults single --onset random --wind calm --max-severity 0.28
  gen data/parts/wide-light $MIX --flights "$(n 70)" --seed 122 --faults single --onset random --wind light --max-severity 0.28
  gen data/parts/wide-moderate $MIX --flights "$(n 70)" --seed 123 --faults single --onset random --wind moderate --max-severity 0.28
  # shellcheck disable=SC2086
  [ -f data/main-wide/manifest.json ] || merge data/main-wide $MAIN_PARTS $WIDE_PARTS
}
data_xl() {  # data/main-wide plus 480 training-only flights (prefix "xl-"): 450 with one rotor
  # damaged 1-20 % from a random onset, 30 healthy; validation and test flights stay data/main-wide's
  data_wide
  gen data/parts/xl-calm $MIX --flights "$(n 150)" --seed 131 --faults single --onset random --wind calm
  gen data/parts/xl-light $MIX --flights "$(n 150)" --seed 132 --faults single --onset random --wind light
  gen data/parts/xl-moderate $MIX --flights "$(n 150)" --seed 133 --faults single --onset random --wind moderate
  gen data/parts/xl-healthy $MIX --flights "$(n 30)" --seed 134 --faults none --wind light
  # shellcheck disable=SC2086
  [ -f data/main-xl/manifest.json ] || merge data/main-xl $MAIN_PARTS $WIDE_PARTS $XL_PARTS
}
data_heldout() {  # the shipped models' published test set: data/main's held-out test flights (the
  # split leaves them out) and 75 more healthy flights (seeds no training set uses), so that the
  # false-alarm figure rests on more than an hour of healthy flight
  data_wide
  gen data/parts/heldout-healthy-calm $MIX --flights "$(n 25)" --seed 701 --faults none --wind calm
  gen data/parts/heldout-healthy-light $MIX --flights "$(n 25)" --seed 702 --faults none --wind light
  gen data/parts/heldout-healthy-moderate $MIX --flights "$(n 25)" --seed 703 --faults none --wind moderate
  # shellcheck disable=SC2086
  [ -f data/heldout/manifest.json ] || merge data/heldout $MAIN_PARTS \
    data/parts/heldout-healthy-{calm,light,moderate}
}

member() {  # NAME DATA CONFIG INIT_SEED: one network on the config's split
  [ -f "runs/$1/baseline.json" ] || $FIT --data "$2" --out "runs/$1" --config "$3" --init-seed "$4"; }
ship() {  # NAME RUN: the run exported into models/NAME.onnx, its metadata recording its flights
  "$BIN/fdi-train" export "runs/$2" --out "models/$1.onnx" --name "$1"; }

rpm() {  # models/hexa-x-rpm.onnx: two runs of hexa-x-rpm.yaml averaged in one network; the
  # damage-response correction for calibrated vehicles fitted on protocol (f)'s training airframes
  data_wide; data_f
  member x-rpm-s1 data/main-wide training/configs/hexa-x-rpm.yaml 1
  member x-rpm-s2 data/main-wide training/configs/hexa-x-rpm.yaml 2
  "$BIN/fdi-train" ensemble runs/x-rpm-s1 runs/x-rpm-s2 --out runs/x-rpm-ens2
  ship hexa-x-rpm x-rpm-ens2
  "$BIN/fdi-train" response --model models/hexa-x-rpm.onnx --data data/af-train --calibration data/af-train-cal --write
  noise_card hexa-x-rpm data/main-wide; }
pwm() {  # models/hexa-x-pwm.onnx: two runs of hexa-x-pwm.yaml, the response fitted on motor outputs
  data_wide; data_f
  member x-pwm-s1 data/main-wide training/configs/hexa-x-pwm.yaml 1
  member x-pwm-s2 data/main-wide training/configs/hexa-x-pwm.yaml 2
  "$BIN/fdi-train" ensemble runs/x-pwm-s1 runs/x-pwm-s2 --out runs/x-pwm-ens2
  ship hexa-x-pwm x-pwm-ens2
  "$BIN/fdi-train" response --model models/hexa-x-pwm.onnx --data data/af-train --calibration data/af-train-cal-pwm --write
  noise_card hexa-x-pwm data/main-wide; }
noise_card() {  # NAME DATA: the rotor-channel noise of models/NAME.onnx's training flights (in DATA)
  # written into its card, the domain the daemon judges it in (monitor.model.noise)
  "$BIN/python" -m training.noisedomain --model "models/$1.onnx" --data "$2" \
    --out "docs/results/noisedomain/$1.json" --apply
  "$BIN/python" -m training.noisedomain --model "models/$1.onnx" --data "$2" --flights test \
    --out "docs/results/noisedomain/$1-test.json"; }
noise() {  # the noise cards of the shipped hexa-X models, without training them again
  data_wide
  noise_card hexa-x-rpm data/main-wide
  noise_card hexa-x-pwm data/main-wide
  # the shipped hexa-X pairs on realistic flights, as the daemon replays them: a flight out of
  # the noise domain judged by models/realistic (the default), and the noise check off (every
  # window judged by the shipped models; docs/realism.md)
  gen_realistic data/realism-exp --preset paper-experiment --flights 1 --seed 4242
  gen_realistic data/realism-healthy $MIX --flights "$(n 80)" --seed 4243 --faults none --wind calm
  local set ch args
  for set in healthy exp; do
    for ch in pwm rpm; do
      args=(--model "models/hexa-x-$ch.onnx" --several "models/hexa-x-$ch-several.onnx")
      [ "$ch" = rpm ] || args+=(--in-flight models/hexa-x-pwm-inflight.onnx)
      "$BIN/python" benchmarks/eval_multi_damage.py "data/realism-$set" "${args[@]}" \
        --noisy-models models/realistic --out "benchmarks/results/eval_noisy_${ch}_$set.json"
      "$BIN/python" benchmarks/eval_multi_damage.py "data/realism-$set" "${args[@]}" --noise-margin 0 \
        --out "benchmarks/results/eval_noise_domain_${ch}_${set}_off.json"
    done
    # fdi-train evaluate as the daemon judges (the hand-over to models/realistic included)
    $EVAL --model models/hexa-x-rpm.onnx --data "data/realism-$set" --out "reports/realism-$set-rpm-daemon" \
      --no-plots
    $EVAL --model models/hexa-x-pwm.onnx --data "data/realism-$set" --out "reports/realism-$set-pwm-daemon" \
      --no-plots --in-flight-baseline auto --in-flight-model models/hexa-x-pwm-inflight.onnx
  done; }
pwm_inflight() {  # models/hexa-x-pwm-inflight.onnx: three runs of hexa-x-pwm-inflight.yaml on
  # data/main-xl, the two whose average has the lowest validation MSE kept (two members: 0.2 ms)
  data_xl
  local s
  for s in 1 2 3; do member "x-pwm-inflight-s$s" data/main-xl training/configs/hexa-x-pwm-inflight.yaml "$s"; done
  "$BIN/fdi-train" ensemble runs/x-pwm-inflight-s{1,2,3} --members 2 --out runs/x-pwm-inflight-ens2
  ship hexa-x-pwm-inflight x-pwm-inflight-ens2; }

shipped() {  # the published figures (docs/results): each shipped model as the daemon runs it by
  # default; accuracy on its 106 held-out test flights (test-*), false alarms with the 75 extra
  # healthy flights (shipped-*, data/heldout). evaluate leaves out every flight a model trained or
  # validated on, by name and by log hash, and names them.
  data_heldout
  local pair=(--in-flight-baseline auto --in-flight-model models/hexa-x-pwm-inflight.onnx) d
  for d in main-wide:test heldout:shipped; do
    $EVAL --model models/hexa-x-rpm.onnx --data "data/${d%%:*}" --out "reports/${d##*:}-rpm"
    $EVAL --model models/hexa-x-pwm.onnx --data "data/${d%%:*}" --out "reports/${d##*:}-pwm" "${pair[@]}"
    $EVAL --model models/hexa-x-pwm.onnx --data "data/${d%%:*}" --out "reports/${d##*:}-pwm-alone" --no-plots
  done
  # the pair's row on its test flights, in the card of the model for after the baseline
  "$BIN/fdi-train" export runs/x-pwm-inflight-ens2 --out models/hexa-x-pwm-inflight.onnx \
    --name hexa-x-pwm-inflight --metrics reports/test-pwm/metrics.json; }

fit_eval() {  # NAME DATA CONFIG [TEST_DATA] [evaluate args...]; FIT_FLAGS: more fdi-train fit flags
  local name=$1 data=$2 cfg=$3 test=${4:-$2}; shift 4 || shift $#
  # shellcheck disable=SC2086  # FIT_FLAGS is a list of flags
  [ -f "runs/$name/baseline.json" ] || $FIT --data "$data" --out "runs/$name" --config "$cfg" ${FIT_FLAGS:-}
  "$BIN/fdi-train" export "runs/$name" --out "runs/$name/model.onnx" --name "$name"
  $EVAL --model "runs/$name/model.onnx" --data "$test" --out "reports/$name" \
    --baseline "runs/$name/baseline.json" "$@"
}

data_c() { gen data/paper-sim --preset paper-sim --seed 301
  # five times the flights (does more data make damage on every rotor learnable?)
  gen data/parts/paper-sim-2 --preset paper-sim --seed 302 --flights "$(n 800)"
  [ -f data/paper-sim-big/manifest.json ] || merge data/paper-sim-big data/paper-sim data/parts/paper-sim-2
  # 200 healthy flights of the paper's mission (1.7 h): the false-alarm figure
  gen data/paper-sim-healthy --duration 30 --mission paper --wind calm --faults none --flights "$(n 200)" --seed 303; }
data_d() {  # train on the paper's five levels, test on unseen ones (between and beyond)
  gen data/parts/sev-train $MIX --flights "$(n 100)" --seed 401 --faults single --onset random --wind light --severities 0,0.05,0.1,0.15,0.2
  gen data/parts/sev-test $MIX --flights "$(n 40)" --seed 402 --faults single --onset random --wind light --severities 0.075,0.125,0.25,0.3 --max-severity 0.3
  gen data/parts/sev-healthy $MIX --flights "$(n 80)" --seed 403 --faults none --wind light
  [ -f data/sev-test/manifest.json ] || merge data/sev-test data/parts/sev-test data/parts/sev-healthy
}
data_e() {  # train calm + light, test moderate + strong
  data_main
  [ -f data/wind-train/manifest.json ] || merge data/wind-train data/parts/main-{calm,light} \
    data/parts/main2-{calm,light} data/parts/healthy-{calm,light} data/parts/healthy2-mix
  gen data/parts/wind-moderate $MIX --flights "$(n 15)" --seed 501 --faults single --onset random --wind moderate
  gen data/parts/wind-strong $MIX --flights "$(n 15)" --seed 502 --faults single --onset random --wind strong
  gen data/parts/wind-healthy-strong $MIX --flights "$(n 45)" --seed 503 --faults none --wind strong
  gen data/parts/wind-healthy-moderate $MIX --flights "$(n 35)" --seed 504 --faults none --wind moderate
  [ -f data/wind-test/manifest.json ] || merge data/wind-test data/parts/wind-{moderate,strong,healthy-strong,healthy-moderate} data/parts/healthy-moderate
}
cal_af() {  # HEALTHY_DATA OUT PER_AIRFRAME ROTOR_CHANNEL: one calibration file per airframe
  [ -d "$2" ] || "$BIN/python" -m training.protocols calibrate-airframes "$1" "$2" --per-airframe "$3" \
    --rotor-channel "$4"; }
data_f() {  # 8 training airframes; 4 unseen ones, each with separate healthy calibration flights
  gen data/parts/af-train $MIX --flights "$(n 100)" --seed 601 --faults single --onset random --wind light --airframes 8 --airframe-seed 1
  gen data/parts/af-train-healthy $MIX --flights "$(n 16)" --seed 602 --faults none --wind light --airframes 8 --airframe-seed 1
  [ -f data/af-train/manifest.json ] || merge data/af-train data/parts/af-train data/parts/af-train-healthy
  gen data/parts/af-test $MIX --flights "$(n 40)" --seed 603 --faults single --onset random --wind light --airframes 4 --airframe-seed 99
  gen data/parts/af-test-healthy $MIX --flights "$(n 8)" --seed 604 --faults none --wind light --airframes 4 --airframe-seed 99
  gen data/parts/af-cal $MIX --flights "$(n 8)" --seed 605 --faults none --wind light --airframes 4 --airframe-seed 99
  [ -f data/af-test/manifest.json ] || merge data/af-test data/parts/af-test data/parts/af-test-healthy
  cal_af data/parts/af-cal data/af-cal 1 auto
  cal_af data/parts/af-cal data/af-cal-pwm 1 pwm
  # false alarms on the unseen airframes: the 8 healthy test flights and 75 more (over an hour)
  gen data/parts/af-heldout-healthy $MIX --flights "$(n 75)" --seed 704 --faults none --wind light --airframes 4 --airframe-seed 99
  [ -f data/af-healthy/manifest.json ] || merge data/af-healthy data/parts/af-test-healthy data/parts/af-heldout-healthy
  # the training airframes' calibrations (their own healthy flights): what the shipped models'
  # damage-response correction is fitted on (fdi-train response), never the test airframes
  cal_af data/parts/af-train-healthy data/af-train-cal 2 auto
  cal_af data/parts/af-train-healthy data/af-train-cal-pwm 2 pwm
}

proto_a() {  # the paper's network on the shipped models' data and one member's CPU budget; its
  # false alarms with the shipped models' 75 extra healthy flights (data/heldout)
  data_heldout
  fit_eval a-paper-w data/main-wide training/configs/paper.yaml
  $EVAL --model runs/a-paper-w/model.onnx --data data/heldout --out reports/a-paper-w-heldout \
    --baseline runs/a-paper-w/baseline.json --no-plots; }
data_proto_healthy() {  # 90 healthy flights of data/main's kind (1.25 h; seeds no training set
  # uses): the false-alarm figures of protocol (b)
  gen data/parts/proto-healthy-calm $MIX --flights "$(n 30)" --seed 711 --faults none --wind calm
  gen data/parts/proto-healthy-light $MIX --flights "$(n 30)" --seed 712 --faults none --wind light
  gen data/parts/proto-healthy-moderate $MIX --flights "$(n 30)" --seed 713 --faults none --wind moderate
  [ -f data/proto-healthy/manifest.json ] || merge data/proto-healthy data/parts/proto-healthy-{calm,light,moderate}
}
healthy_eval() {  # NAME DATA [evaluate args...]: run NAME's model on healthy flights (false alarms)
  local name=$1 data=$2; shift 2
  $EVAL --model "runs/$name/model.onnx" --data "$data" --out "reports/$name-healthy" --no-plots "$@"
}
proto_b() {  # the same network and budget on a random window split and on a split by flight
  data_main; data_proto_healthy
  local b
  for b in random:random flight:flight; do
    FIT_FLAGS="--split ${b##*:}" fit_eval "b-${b%%:*}" data/main training/configs/compact-random.yaml data/main --no-plots
    healthy_eval "b-${b%%:*}" data/proto-healthy
  done
  # the random split scores each window alone: the split by flight scored alike
  $EVAL --model runs/b-flight/model.onnx --data data/main --out reports/b-flight-alone --smooth-s 0 --no-plots; }
proto_c() { data_c; fit_eval c-paper-sim-big data/paper-sim-big training/configs/compact-w96.yaml
  healthy_eval c-paper-sim-big data/paper-sim-healthy; }
# (d) and (e): alerts on the test sets with their healthy flights; accuracy on the damaged ones
proto_d() { data_d; fit_eval d-severities-w96 data/parts/sev-train training/configs/compact-w96.yaml data/sev-test
  [ -f data/sev-test-damaged/manifest.json ] || merge data/sev-test-damaged data/parts/sev-test
  $EVAL --model runs/d-severities-w96/model.onnx --data data/sev-test-damaged --out reports/d-severities-w96-damaged --no-plots; }
proto_e() { data_e; fit_eval e-wind-w96-cgfree data/wind-train training/configs/compact-w96-cgfree.yaml data/wind-test
  [ -f data/wind-test-damaged/manifest.json ] || merge data/wind-test-damaged data/parts/wind-{moderate,strong}
  $EVAL --model runs/e-wind-w96-cgfree/model.onnx --data data/wind-test-damaged --out reports/e-wind-w96-cgfree-damaged --no-plots; }
proto_f() {  # the shipped models on 4 unseen airframes: uncalibrated, and calibrated from one
  # healthy flight of each (the motor-output pair learning each flight's baseline, its default);
  # and a network trained on 8 airframes
  data_f
  $EVAL --model models/hexa-x-rpm.onnx --data data/af-test --out reports/f-rpm --no-plots
  $EVAL --model models/hexa-x-rpm.onnx --data data/af-test --out reports/f-rpm-calibrated --no-plots \
    --calibration data/af-cal
  local pair=(--in-flight-baseline auto --in-flight-model models/hexa-x-pwm-inflight.onnx)
  $EVAL --model models/hexa-x-pwm.onnx --data data/af-test --out reports/f-pwm --no-plots "${pair[@]}"
  $EVAL --model models/hexa-x-pwm.onnx --data data/af-test --out reports/f-pwm-calibrated --no-plots \
    --calibration data/af-cal-pwm "${pair[@]}"
  $EVAL --model models/hexa-x-rpm.onnx --data data/af-healthy --out reports/f-rpm-healthy --no-plots
  $EVAL --model models/hexa-x-rpm.onnx --data data/af-healthy --out reports/f-rpm-calibrated-healthy \
    --no-plots --calibration data/af-cal
  $EVAL --model models/hexa-x-pwm.onnx --data data/af-healthy --out reports/f-pwm-calibrated-healthy \
    --no-plots --calibration data/af-cal-pwm "${pair[@]}"
  fit_eval f-airframes data/af-train training/configs/compact-airframes.yaml data/af-test
  $EVAL --model runs/f-airframes/model.onnx --data data/af-test --out reports/f-airframes-calibrated \
    --baseline runs/f-airframes/baseline.json --calibration data/af-cal
  healthy_eval f-airframes data/af-healthy --calibration data/af-cal
  data_wide  # more data: the same 8 airframes plus the reference airframe's flights of data/main-wide
  # shellcheck disable=SC2086
  [ -f data/af-train-big/manifest.json ] || merge data/af-train-big $MAIN_PARTS $WIDE_PARTS \
    data/parts/af-train data/parts/af-train-healthy
  fit_eval f-airframes-big data/af-train-big training/configs/compact-airframes-big.yaml data/af-test
  $EVAL --model runs/f-airframes-big/model.onnx --data data/af-test --out reports/f-airframes-big-calibrated \
    --baseline runs/f-airframes-big/baseline.json --calibration data/af-cal
  healthy_eval f-airframes-big data/af-healthy --calibration data/af-cal; }

real() {  # motor-output shares of a real quadcopter with a cut propeller (training/crazypad.py)
  "$BIN/fdi-train" crazypad --data ../shared/data/fault_datasets/crazypad --out reports/crazypad; }

realistic_parts() {  # FRAME PREFIX SEED: five parts on the realistic simulator (every realism effect
  # on, drawn per vehicle and flight), 10 drawn airframes each, flight seeds SEED+1..5 and airframe
  # seeds SEED/10+1..5: severities 0-20 % from a random onset in calm, light and moderate wind,
  # and healthy flights in light and moderate wind
  local f="--frame $1 --duration 60 --mission mix --airframes 10" p=data/parts/$2 s=$3 a=$(( $3 / 10 ))
  gen_realistic "$p-calm" $f --flights "$(n 50)" --seed $((s + 1)) --airframe-seed $((a + 1)) --faults single --onset random --wind calm
  gen_realistic "$p-light" $f --flights "$(n 50)" --seed $((s + 2)) --airframe-seed $((a + 2)) --faults single --onset random --wind light
  gen_realistic "$p-moderate" $f --flights "$(n 40)" --seed $((s + 3)) --airframe-seed $((a + 3)) --faults single --onset random --wind moderate
  gen_realistic "$p-healthy-light" $f --flights "$(n 20)" --seed $((s + 4)) --airframe-seed $((a + 4)) --faults none --wind light
  gen_realistic "$p-healthy-moderate" $f --flights "$(n 20)" --seed $((s + 5)) --airframe-seed $((a + 5)) --faults none --wind moderate
}
data_quad() {  # quad-X on the realistic simulator: 50 drawn airframes, 40 healthy flights (x SCALE)
  realistic_parts quad-x q 600
  [ -f data/quad/manifest.json ] || merge data/quad data/parts/q-{calm,light,moderate,healthy-light,healthy-moderate}
}
quad() {  # models/quad-x-pwm.onnx and quad-x-pwm-inflight.onnx: a compact network on data/quad's
  # training flights as they are (the daemon's model until the in-flight baseline is learnt, and
  # with an airframe calibration), one on the same flights calibrated by their own in-flight
  # baseline (for after it); their alert levels chosen on the validation flights
  # (training.alertlevels), then scored on the split's held-out test flights
  data_quad
  fit_eval quad-x-pwm data/quad training/configs/quad-x-pwm.yaml data/quad --no-plots --in-flight-baseline auto \
    --in-flight-model none
  $EVAL --model runs/quad-x-pwm/model.onnx --data data/quad --out reports/quad-x-pwm-noifb \
    --baseline runs/quad-x-pwm/baseline.json --no-plots
  local inf=runs/quad-x-pwm-inflight
  [ -f "$inf/baseline.json" ] || $FIT --data data/quad --out "$inf" --config training/configs/quad-x-pwm-inflight.yaml
  levelled_pair quad-x-pwm runs/quad-x-pwm "$inf" data/quad models quad-x-pwm-pair
  # the same pair at the daemon's default levels (warning 5 %, 1 s average), not the card's
  $EVAL --model models/quad-x-pwm.onnx --in-flight-baseline auto --data data/quad --no-plots \
    --out reports/quad-x-pwm-pair-default-levels --warning-severity 0.05 --smooth-s 1
  noisefloor data/quad quad-x; }
quad_rpm() {  # models/quad-x-rpm.onnx, quad-X with ESC RPM (docs/frames.md, "quad-X with ESC
  # RPM"): the quad-X recipe on the rpm of data/quad (quad-x-rpm.yaml, runs/quad-rpm-models) and
  # of data/quad-xl (quad-x-rpm-xl.yaml, runs/quad-rpm-xl-models), and on data/quad-xl with the
  # layout's symmetries (quad-x-rpm-xl-sym.yaml: shipped, chosen on the validation flights), each
  # with its alert levels chosen on the validation flights and data/quad-valhealthy, scored on
  # the test flights and on data/quad-healthy; the shipped one also with the in-flight baseline;
  # quad-x-rpm-sym.yaml and quad-x-rpm-mirror.yaml (data/quad with the symmetries, with the mirror
  # alone): their validation MSE only
  data_quad_xl; quad_valhealthy; quad_healthy_data
  local run d m
  for run in quad-x-rpm:data/quad:runs/quad-rpm-models quad-x-rpm-xl:data/quad-xl:runs/quad-rpm-xl-models \
    quad-x-rpm-xl-sym:data/quad-xl:models; do
    IFS=: read -r run d m <<< "$run"
    [ -f "runs/$run/baseline.json" ] || $FIT --data "$d" --out "runs/$run" --config "training/configs/$run.yaml"
    mkdir -p "$m"
    levelled_model quad-x-rpm "runs/$run" "$d" "$m" "$run" data/quad-valhealthy
    $EVAL --model "$m/quad-x-rpm.onnx" --data data/quad-healthy --out "reports/$run-healthy" --no-plots
  done
  for run in quad-x-rpm-sym quad-x-rpm-mirror; do
    [ -f "runs/$run/baseline.json" ] || $FIT --data data/quad --out "runs/$run" --config "training/configs/$run.yaml"
  done
  $EVAL --model models/quad-x-rpm.onnx --data data/quad --out reports/quad-x-rpm-xl-sym-inflight --no-plots \
    --in-flight-baseline on --in-flight-model none
  $EVAL --model models/quad-x-rpm.onnx --data data/quad-healthy --out reports/quad-x-rpm-xl-sym-inflight-healthy \
    --no-plots --in-flight-baseline on --in-flight-model none; }
quad_limits() {  # docs/frames.md "What can be reached": the quiet levels of quad-x-rpm and of the
  # quad-X pair against the averaging of their estimates (1-30 s) on the 1.24 validation hours,
  # quad-x-rpm's recipe averaged over three initialisations (fdi-train ensemble), and with a model
  # for after the in-flight baseline (neither shipped)
  data_quad_xl; quad_valhealthy
  [ -f runs/quad-x-rpm-xl-sym/baseline.json ] || quad_rpm
  local h=(--healthy data/quad-valhealthy) a=(--smooth-s 1,3,5,10,20,30) k m=runs/quad-rpm-ens-models
  "$BIN/python" -m training.alertlevels --model models/quad-x-rpm.onnx --data data/quad-xl "${h[@]}" "${a[@]}" \
    --out reports/alertlevels/quad-x-rpm-averages.json
  "$BIN/python" -m training.alertlevels --model models/quad-x-pwm.onnx --data data/quad "${h[@]}" "${a[@]}" \
    --out reports/alertlevels/quad-x-pwm-pair-averages.json
  member quad-x-rpm-xl-sym-s1 data/quad-xl training/configs/quad-x-rpm-xl-sym.yaml 1
  member quad-x-rpm-xl-sym-s2 data/quad-xl training/configs/quad-x-rpm-xl-sym.yaml 2
  local runs=(runs/quad-x-rpm-xl-sym runs/quad-x-rpm-xl-sym-s1 runs/quad-x-rpm-xl-sym-s2)
  "$BIN/fdi-train" ensemble "${runs[@]}" --out runs/quad-x-rpm-xl-sym-ens3
  "$BIN/fdi-train" ensemble "${runs[@]}" --members 2 --out runs/quad-x-rpm-xl-sym-ens2
  mkdir -p $m
  for k in 2 3; do
    "$BIN/fdi-train" export "runs/quad-x-rpm-xl-sym-ens$k" --out "$m/quad-x-rpm-ens$k.onnx" --name quad-x-rpm
    "$BIN/python" -m training.alertlevels --model "$m/quad-x-rpm-ens$k.onnx" --data data/quad-xl "${h[@]}" \
      --out "reports/alertlevels/quad-x-rpm-xl-sym-ens$k.json" --apply
  done
  # quad-x-rpm with a model for after the in-flight baseline (not shipped)
  rpm_pair quad-x-rpm runs/quad-x-rpm-xl-sym runs/quad-x-rpm-inflight-xl-sym \
    training/configs/quad-x-rpm-inflight-xl-sym.yaml data/quad-xl data/quad-valhealthy \
    runs/quad-rpm-pair-models quad-x-rpm-pair data/quad data/quad-healthy; }
rpm_pair() {  # NAME RUN INF CONFIG DATA VALHEALTHY DIR REPORT TEST HEALTHY: the RPM network of RUN
  # with a model for after the in-flight baseline (INF, fitted by CONFIG on DATA) in DIR, their
  # alert levels chosen with the baseline on (an RPM vehicle learns none by default) on DATA's
  # validation flights and VALHEALTHY, the pair scored with it on TEST and HEALTHY
  # (reports/REPORT, reports/REPORT-healthy)
  local name=$1 run=$2 inf=$3 data=$5 dir=$7 report=$8
  local on=(--in-flight-baseline on --in-flight-model "$dir/$name-inflight.onnx")
  [ -f "$inf/baseline.json" ] || $FIT --data "$data" --out "$inf" --config "$4"
  mkdir -p "$dir"
  "$BIN/fdi-train" export "$run" --out "$dir/$name.onnx" --name "$name"
  "$BIN/fdi-train" export "$inf" --out "$dir/$name-inflight.onnx" --name "$name-inflight"
  "$BIN/python" -m training.alertlevels --model "$dir/$name.onnx" --data "$data" --healthy "$6" \
    --in-flight-baseline on --out "reports/alertlevels/$report.json" --apply
  $EVAL --model "$dir/$name.onnx" --data "$9" --out "reports/$report" --no-plots "${on[@]}"
  $EVAL --model "$dir/$name.onnx" --data "${10}" --out "reports/$report-healthy" --no-plots "${on[@]}"; }
noisefloor() {  # DATA FRAME: the severity noise floor of both rotor channels (docs/frames.md)
  local c
  for c in pwm rpm; do
    "$BIN/python" -m training.noisefloor --sim "$1" --channel $c --out "docs/results/noisefloor/$2-$c.json"
  done; }
unseen_test() {  # FRAME PREFIX SEED AIRFRAME_SEED: FRAME on 4 drawn airframes of AIRFRAME_SEED (never a
  # training one), 40 damaged and 8 healthy flights (data/PREFIX-test, flight seeds SEED+1..2)
  local q="--frame $1 --duration 60 --mission mix --airframes 4 --airframe-seed $4" p=data/parts/$2
  gen_realistic $p-test $q --flights "$(n 40)" --seed $(($3 + 1)) --faults single --onset random --wind light
  gen_realistic $p-test-healthy $q --flights "$(n 8)" --seed $(($3 + 2)) --faults none --wind light
  [ -f data/$2-test/manifest.json ] || merge data/$2-test $p-test $p-test-healthy
}
data_unseen() {  # FRAME PREFIX SEED: FRAME on 4 unseen drawn airframes of the realistic simulator
  # (airframe seed 199, never a training one): unseen_test's test flights (data/PREFIX-test), 8
  # healthy calibration flights (one per airframe and rotor channel: data/PREFIX-cal,
  # data/PREFIX-cal-pwm), 75 more healthy flights (data/PREFIX-healthy); flight seeds SEED+1..4
  local q="--frame $1 --duration 60 --mission mix --airframes 4 --airframe-seed 199" p=data/parts/$2 s=$3
  unseen_test "$1" "$2" "$3" 199
  gen_realistic $p-cal $q --flights "$(n 8)" --seed $((s + 3)) --faults none --wind light
  cal_af $p-cal data/$2-cal 1 rpm
  cal_af $p-cal data/$2-cal-pwm 1 pwm
  gen_realistic $p-heldout-healthy $q --flights "$(n 75)" --seed $((s + 4)) --faults none --wind light
  [ -f data/$2-healthy/manifest.json ] || merge data/$2-healthy $p-test-healthy $p-heldout-healthy
}
data_choice() {  # FRAME PREFIX SEED: unseen_test on 4 more unseen airframes (airframe seed 198), on
  # which a choice between recipes for unseen airframes is made; never a test set
  unseen_test "$1" "$2" "$3" 198
}
score_unseen() {  # PREFIX RPM PWM INFLIGHT SET...: the RPM model and the motor-output pair (PWM,
  # then INFLIGHT after the in-flight baseline) on data/PREFIX-SET, each uncalibrated and
  # calibrated by data/PREFIX-cal (-pwm): reports/PREFIX-SET-{rpm,pwm}[-calibrated]
  local p=$1 rpm=$2 pwm=$3 d
  local pair=(--in-flight-baseline auto --in-flight-model "$4")
  shift 4
  for d in "$@"; do
    $EVAL --model "$rpm" --data "data/$p-$d" --out "reports/$p-$d-rpm" --no-plots
    $EVAL --model "$rpm" --data "data/$p-$d" --out "reports/$p-$d-rpm-calibrated" --no-plots --calibration "data/$p-cal"
    $EVAL --model "$pwm" --data "data/$p-$d" --out "reports/$p-$d-pwm" --no-plots "${pair[@]}"
    $EVAL --model "$pwm" --data "data/$p-$d" --out "reports/$p-$d-pwm-calibrated" --no-plots \
      --calibration "data/$p-cal-pwm" "${pair[@]}"
  done; }
data_quad_f() {  # data_unseen and data_choice for quad-X, and 12 healthy flights of 5 minutes on
  # data_unseen's airframes (data/qaf-long, 1 h): a drift that a 60 s flight is too short to show
  data_unseen quad-x qaf 670; data_choice quad-x qafv 675
  local q="--frame quad-x --duration 300 --mission mix --airframes 4 --airframe-seed 199"
  gen_realistic data/parts/qaf-long-light $q --flights "$(n 6)" --seed 678 --faults none --wind light
  gen_realistic data/parts/qaf-long-moderate $q --flights "$(n 6)" --seed 679 --faults none --wind moderate
  [ -f data/qaf-long/manifest.json ] || merge data/qaf-long data/parts/qaf-long-{light,moderate}
  # damage there from take-off on the choice airframes, with 40 healthy flights and one
  # calibration flight per airframe (data/qafv-takeoff, data/qafv-cal-pwm): what the in-flight
  # baseline's take-off check catches
  q="--frame quad-x --duration 60 --mission mix --airframes 4 --airframe-seed 198"
  gen_realistic data/parts/qafv-cal $q --flights "$(n 8)" --seed 691 --faults none --wind light
  gen_realistic data/parts/qafv-healthy $q --flights "$(n 40)" --seed 692 --faults none --wind light
  gen_realistic data/parts/qafv-start $q --flights "$(n 40)" --seed 693 --faults single --onset start --wind light
  [ -f data/qafv-takeoff/manifest.json ] || merge data/qafv-takeoff data/parts/qafv-{start,healthy}
  cal_af data/parts/qafv-cal data/qafv-cal-pwm 1 pwm
}
quad_f() {  # docs/frames.md "quad-X on unseen airframes": the shipped quad-X models on data_quad_f's
  # airframes, uncalibrated and calibrated from one healthy flight of each (the motor-output pair
  # learning each flight's baseline, its default), and on their healthy hour; the quad-X RPM
  # network without the layout's symmetries (quad_rpm's runs/quad-rpm-xl-models) beside the
  # shipped one on the choice airframes (quad_rpm runs it first where it is missing)
  data_quad_f; data_quad_xl
  [ -f runs/quad-rpm-xl-models/quad-x-rpm.onnx ] || quad_rpm
  local pair=(--in-flight-baseline auto --in-flight-model models/quad-x-pwm-inflight.onnx) d
  score_unseen qaf models/quad-x-rpm.onnx models/quad-x-pwm.onnx models/quad-x-pwm-inflight.onnx test healthy long
  # the RPM networks with and without the layout's symmetries (quad_rpm) on the choice airframes
  $EVAL --model models/quad-x-rpm.onnx --data data/qafv-test --out reports/qafv-rpm --no-plots
  $EVAL --model runs/quad-rpm-xl-models/quad-x-rpm.onnx --data data/qafv-test --out reports/qafv-rpm-xl --no-plots
  # damage from take-off: the pair with its calibration, with and without the in-flight baseline
  $EVAL --model models/quad-x-pwm.onnx --data data/qafv-takeoff --out reports/qafv-takeoff-pwm --no-plots \
    --calibration data/qafv-cal-pwm "${pair[@]}"
  $EVAL --model models/quad-x-pwm.onnx --data data/qafv-takeoff --out reports/qafv-takeoff-pwm-noifb --no-plots \
    --calibration data/qafv-cal-pwm
  $EVAL --model models/quad-x-rpm.onnx --data data/qafv-takeoff --out reports/qafv-takeoff-rpm --no-plots
  # a network that reads a damage against the airframe's calibration (quad-x-pwm-xl-airframes.yaml;
  # at the pair's card levels), beside the pair before its baseline with the same calibrations
  local r=runs/quad-x-pwm-xl-airframes m=runs/quad-af-models/quad-x-pwm.onnx
  [ -f "$r/baseline.json" ] || $FIT --data data/quad-xl --out "$r" --config training/configs/quad-x-pwm-xl-airframes.yaml
  mkdir -p runs/quad-af-models
  "$BIN/fdi-train" export "$r" --out $m --name quad-x-pwm-airframes \
    --alert-levels docs/results/alertlevels/quad-x-pwm-pair.json  # the pair's card levels
  $EVAL --model $m --data data/qafv-takeoff --out reports/qafv-takeoff-pwm-airframes --no-plots --calibration data/qafv-cal-pwm
  for d in test healthy; do
    $EVAL --model $m --data data/qaf-$d --out reports/qaf-$d-pwm-airframes --no-plots --calibration data/qaf-cal-pwm
    $EVAL --model models/quad-x-pwm.onnx --data data/qaf-$d --out reports/qaf-$d-pwm-noifb-calibrated --no-plots \
      --calibration data/qaf-cal-pwm
  done
  # the pair against a reference of two 5-minute healthy flights per airframe (data/qaf-long's
  # first two) instead of one calibration flight: is a one-flight reference why it abandons?
  cal_af data/qaf-long data/qaf-cal2-pwm 2 pwm
  for d in test healthy; do
    $EVAL --model models/quad-x-pwm.onnx --data data/qaf-$d --out reports/qaf-$d-pwm-calibrated2 --no-plots \
      --calibration data/qaf-cal2-pwm "${pair[@]}"
  done; }
data_hexa_f() { data_unseen hexa-x haf 680; data_choice hexa-x hafv 684; }
hexa_f() {  # docs/frames.md "hexa-X on unseen airframes": models/realistic/hexa-x-rpm.onnx and the
  # realistic motor-output pair of models/experimental on data_hexa_f's test airframes,
  # uncalibrated and calibrated from one healthy flight of each, and on their healthy hour; the
  # RPM network with the layout's mirror (hexa-x-rpm-realistic-mirror.yaml, its levels chosen by
  # the shipped one's rule) beside the shipped one on the choice airframes (data/hafv-test)
  data_hexa_f; data_hexa_real; hexa_real_valhealthy
  local m=runs/hexa-real-mirror-models r=runs/hexa-x-rpm-real-mirror
  score_unseen haf models/realistic/hexa-x-rpm.onnx models/experimental/hexa-x-pwm.onnx \
    models/experimental/hexa-x-pwm-inflight.onnx test healthy
  [ -f "$r/baseline.json" ] || $FIT --data data/hexa-real --out "$r" --config training/configs/hexa-x-rpm-realistic-mirror.yaml
  mkdir -p $m
  levelled_model hexa-x-rpm "$r" data/hexa-real $m hexa-x-rpm-real-mirror data/hexa-real-valhealthy
  $EVAL --model models/realistic/hexa-x-rpm.onnx --data data/hafv-test --out reports/hafv-rpm --no-plots
  $EVAL --model $m/hexa-x-rpm.onnx --data data/hafv-test --out reports/hafv-rpm-mirror --no-plots; }
quad_valhealthy() {  # 80 healthy quad-X flights of the healthy parts' airframes, flight seeds of
  # their own: more healthy hours for the choice of alert levels (training.alertlevels --healthy),
  # never a test set
  local q="--frame quad-x --duration 60 --mission mix --airframes 10"
  gen_realistic data/parts/q-valhealthy-light $q --flights 40 --seed 608 --airframe-seed 64 --faults none --wind light
  gen_realistic data/parts/q-valhealthy-moderate $q --flights 40 --seed 609 --airframe-seed 65 --faults none --wind moderate
  [ -f data/quad-valhealthy/manifest.json ] || merge data/quad-valhealthy data/parts/q-valhealthy-{light,moderate}
}
xl_parts() {  # FRAME PARTS XL SEED ASEED OUT: OUT is data/parts/PARTS-* (the frame's realistic
  # parts) plus 1080 training-only flights of 150 more drawn airframes (data/parts/XL-*, prefix
  # XL-: flight seeds SEED..SEED+4, airframe seeds ASEED..ASEED+4); its validation and test
  # flights are those of the frame's own data set
  local q="--frame $1 --duration 60 --mission mix --airframes 30" p=data/parts/$3 s=$4 a=$5
  gen_realistic $p-calm $q --flights 300 --seed $s --airframe-seed $a --faults single --onset random --wind calm
  gen_realistic $p-light $q --flights 300 --seed $((s + 1)) --airframe-seed $((a + 1)) --faults single --onset random --wind light
  gen_realistic $p-moderate $q --flights 240 --seed $((s + 2)) --airframe-seed $((a + 2)) --faults single --onset random --wind moderate
  gen_realistic $p-healthy-light $q --flights 120 --seed $((s + 3)) --airframe-seed $((a + 3)) --faults none --wind light
  gen_realistic $p-healthy-moderate $q --flights 120 --seed $((s + 4)) --airframe-seed $((a + 4)) --faults none --wind moderate
  [ -f "$6/manifest.json" ] || merge "$6" "data/parts/$2"-{calm,light,moderate,healthy-light,healthy-moderate} \
    $p-{calm,light,moderate,healthy-light,healthy-moderate}
}
data_quad_xl() {  # data/quad-xl: data/quad plus 1080 training-only flights of 150 more drawn
  # airframes (prefix qx-; the validation and test flights are data/quad's)
  data_quad
  xl_parts quad-x q qx 661 161 data/quad-xl
}
quad_xl() {  # docs/frames.md "More flights and more healthy hours for quad-X" and "The quad-X
  # motor-output pair with the layout's symmetries": the quad-X pair on data/quad plus 1080
  # training-only flights of 150 more airframes (data/quad-xl), without and with the layout's
  # symmetries (quad-x-pwm*-xl.yaml, quad-x-pwm*-xl-sym.yaml), each pair's levels chosen with
  # data/quad-valhealthy, scored as the shipped pair, on data/quad-healthy and on the real logs
  # (runs/ and reports/ only: not shipped)
  data_quad; data_quad_xl; quad_valhealthy; quad_healthy_data
  local m r s
  for s in "" -sym; do
    m=runs/quad-xl$s-models
    for r in quad-x-pwm-xl$s quad-x-pwm-inflight-xl$s; do
      [ -f "runs/$r/baseline.json" ] || $FIT --data data/quad-xl --out "runs/$r" --config "training/configs/$r.yaml"
    done
    mkdir -p $m
    levelled_pair quad-x-pwm runs/quad-x-pwm-xl$s runs/quad-x-pwm-inflight-xl$s data/quad-xl $m quad-x-pwm-xl$s-pair \
      data/quad-valhealthy
    $EVAL --model $m/quad-x-pwm.onnx --in-flight-baseline auto --data data/quad-healthy \
      --out reports/quad-x-pwm-xl$s-pair-healthy --no-plots
    "$BIN/python" -m training.realflights --logs ../shared/data/real_logs --models $m \
      --out reports/quad-x-pwm-xl$s-real-flights.md
  done
  # the shipped pair's sweep on the same healthy hours (its card's levels are kept: docs/frames.md)
  "$BIN/python" -m training.alertlevels --model models/quad-x-pwm.onnx --data data/quad --healthy data/quad-valhealthy \
    --out reports/alertlevels/quad-x-pwm-pair-valhealthy.json; }
levelled_pair() {  # NAME RUN INFLIGHT_RUN DATA DIR REPORT [HEALTHY]: DIR/NAME.onnx and DIR/NAME-inflight.onnx
  # exported, their alert levels chosen on the validation flights of DATA (and the healthy flights
  # of HEALTHY: reports/alertlevels/REPORT.json) and written into both cards, the pair scored on
  # DATA's test flights (reports/REPORT), and the cards given those figures
  local name=$1 run=$2 inf=$3 data=$4 dir=$5 report=$6 levels="reports/alertlevels/$6.json" more=()
  [ -z "${7:-}" ] || more=(--healthy "$7")
  "$BIN/fdi-train" export "$run" --out "$dir/$name.onnx" --name "$name"
  "$BIN/fdi-train" export "$inf" --out "$dir/$name-inflight.onnx" --name "$name-inflight"
  "$BIN/python" -m training.alertlevels --model "$dir/$name.onnx" --data "$data" --out "$levels" --apply "${more[@]}"
  $EVAL --model "$dir/$name.onnx" --in-flight-baseline auto --data "$data" --out "reports/$report" \
    --baseline "$inf/baseline.json" --no-plots
  "$BIN/fdi-train" export "$run" --out "$dir/$name.onnx" --name "$name" \
    --metrics "reports/$report/metrics.json" --alert-levels "$levels"
  "$BIN/fdi-train" export "$inf" --out "$dir/$name-inflight.onnx" --name "$name-inflight" \
    --metrics "reports/$report/metrics.json" --alert-levels "$levels"; }
levelled_model() {  # NAME RUN DATA DIR REPORT [HEALTHY]: levelled_pair for a model without a model
  # for after the in-flight baseline (ESC RPM): DIR/NAME.onnx, its levels, DATA's test flights
  local name=$1 run=$2 data=$3 dir=$4 report=$5 levels="reports/alertlevels/$5.json" more=()
  [ -z "${6:-}" ] || more=(--healthy "$6")
  "$BIN/fdi-train" export "$run" --out "$dir/$name.onnx" --name "$name"
  "$BIN/python" -m training.alertlevels --model "$dir/$name.onnx" --data "$data" --out "$levels" --apply "${more[@]}"
  $EVAL --model "$dir/$name.onnx" --data "$data" --out "reports/$report" --baseline "$run/baseline.json" --no-plots
  "$BIN/fdi-train" export "$run" --out "$dir/$name.onnx" --name "$name" \
    --metrics "reports/$report/metrics.json" --alert-levels "$levels"; }
realism() {  # docs/realism.md: the shipped hexa-X models on realistic held-out flights (the paper's
  # experiment, 52 flights) and on 80 healthy ones (1.1 h), each with and without the effects
  local set pair=(--in-flight-baseline auto --in-flight-model models/hexa-x-pwm-inflight.onnx)
  gen_realistic data/realism-exp --preset paper-experiment --flights 1 --seed 4242
  gen data/realism-exp-off --preset paper-experiment --flights 1 --seed 4242
  gen_realistic data/realism-healthy $MIX --flights "$(n 80)" --seed 4243 --faults none --wind calm
  gen data/realism-healthy-off $MIX --flights "$(n 80)" --seed 4243 --faults none --wind calm
  for set in exp exp-off healthy healthy-off; do
    # each model alone on every window (no several-rotor model, --noise-margin 0): its own reading
    $EVAL --model models/hexa-x-rpm.onnx --data "data/realism-$set" --out "reports/realism-$set-rpm" --no-plots \
      --several-model none --noise-margin 0
    $EVAL --model models/hexa-x-pwm.onnx --data "data/realism-$set" --out "reports/realism-$set-pwm" --no-plots \
      "${pair[@]}" --several-model none --noise-margin 0
  done
  # the motor-output pair with hexa-x-pwm-several beside it, on every window (the noise check
  # off; with it the daemon hands these flights to models/realistic: the noise protocol)
  for set in exp healthy; do
    $EVAL --model models/hexa-x-pwm.onnx --data "data/realism-$set" --out "reports/realism-$set-pwm-every" \
      --no-plots "${pair[@]}" --noise-margin 0
  done; }
effects() {  # docs/realism.md, "Which effect misleads which model": 20 healthy flights per realism
  # effect with that effect alone on (data/effects/EFFECT; none: every effect off), each shipped
  # hexa-X model alone on every window, and hexa-x-rpm with hexa-x-rpm-several beside it
  local all="vibration asymmetry battery estimator log_format pilot cut airflow idle" e off
  local pair=(--in-flight-baseline auto --in-flight-model models/hexa-x-pwm-inflight.onnx)
  for e in $all none; do
    off=$(tr ' ' '\n' <<< "$all" | grep -vx "$e" | paste -sd,)
    [ -f "data/effects/$e/manifest.json" ] || $GEN --realism-off "$off" --out "data/effects/$e" \
      $MIX --flights 20 --seed 5243 --faults none --wind calm
    $EVAL --model models/hexa-x-pwm.onnx --data "data/effects/$e" --out "reports/effects-$e-pwm" \
      --no-plots "${pair[@]}" --several-model none --noise-margin 0
    $EVAL --model models/hexa-x-rpm.onnx --data "data/effects/$e" --out "reports/effects-$e-rpm" \
      --no-plots --several-model none --noise-margin 0
    $EVAL --model models/hexa-x-rpm.onnx --data "data/effects/$e" --out "reports/effects-$e-rpm-several" \
      --no-plots --noise-margin 0
    # the quad-X models (trained on the realistic simulator), at the alert levels of their cards
    [ -f "data/effects/quad-$e/manifest.json" ] || $GEN --realism-off "$off" --out "data/effects/quad-$e" \
      --frame quad-x $MIX --flights 20 --seed 5243 --faults none --wind calm
    $EVAL --model models/quad-x-pwm.onnx --data "data/effects/quad-$e" --out "reports/effects-quad-$e-pwm" \
      --no-plots --in-flight-baseline auto --in-flight-model models/quad-x-pwm-inflight.onnx
    $EVAL --model models/quad-x-rpm.onnx --data "data/effects/quad-$e" --out "reports/effects-quad-$e-rpm" \
      --no-plots
  done; }
rpm_inflight() {  # docs/realism.md, "ESC RPM with the in-flight baseline": hexa-x-rpm judged with
  # each flight's own baseline (in_flight_baseline.enabled; the model itself after it), alone and
  # with hexa-x-rpm-several beside it (which then reads the same baseline), against the default;
  # on the data sets of rpm, realism, multi and hexa-real (run those first)
  local set ifb=(--in-flight-baseline on --in-flight-model none --noise-margin 0)
  for set in main-wide realism-exp-off realism-exp realism-healthy multi/double multi/triple; do
    $EVAL --model models/hexa-x-rpm.onnx --data "data/$set" --out "reports/rpm-inflight-${set//\//-}" \
      --no-plots "${ifb[@]}" --several-model none
    $EVAL --model models/hexa-x-rpm.onnx --data "data/$set" --out "reports/rpm-inflight-${set//\//-}-several" \
      --no-plots "${ifb[@]}"
    $EVAL --model models/hexa-x-rpm.onnx --data "data/$set" --out "reports/rpm-default-${set//\//-}-several" \
      --no-plots --noise-margin 0
  done
  # the realistic hexa-X RPM network (models/realistic, hexa_real's data sets) with and
  # without the baseline, at the alert levels of its card
  for set in hexa-real hexa-real-healthy; do
    $EVAL --model models/realistic/hexa-x-rpm.onnx --data "data/$set" --out "reports/rpm-inflight-realistic-$set" \
      --no-plots "${ifb[@]}" --several-model none
    $EVAL --model models/realistic/hexa-x-rpm.onnx --data "data/$set" --out "reports/rpm-default-realistic-$set" \
      --no-plots --several-model none
  done; }
quad_healthy_data() {  # 80 more healthy flights of data/quad's airframes (the healthy parts'
  # airframe seeds, other flight seeds): 1.1 h for the false-alarm figure (data/quad-healthy)
  local q="--frame quad-x --duration 60 --mission mix --airframes 10"
  gen_realistic data/parts/q-heldout-light $q --flights 40 --seed 606 --airframe-seed 64 --faults none --wind light
  gen_realistic data/parts/q-heldout-moderate $q --flights 40 --seed 607 --airframe-seed 65 --faults none --wind moderate
  [ -f data/quad-healthy/manifest.json ] || merge data/quad-healthy data/parts/q-heldout-{light,moderate}
}
quad_healthy() {  # the quad-X models on data/quad-healthy
  local m=models
  quad_healthy_data
  $EVAL --model $m/quad-x-pwm.onnx --in-flight-model $m/quad-x-pwm-inflight.onnx --in-flight-baseline auto \
    --data data/quad-healthy --out reports/quad-x-pwm-pair-healthy --no-plots
  $EVAL --model $m/quad-x-pwm.onnx --in-flight-model $m/quad-x-pwm-inflight.onnx --in-flight-baseline auto \
    --data data/quad-healthy --out reports/quad-x-pwm-pair-default-levels-healthy --no-plots \
    --warning-severity 0.05 --smooth-s 1
  $EVAL --model $m/quad-x-pwm.onnx --in-flight-model none --in-flight-baseline auto \
    --data data/quad-healthy --out reports/quad-x-pwm-healthy --no-plots
  $EVAL --model $m/quad-x-pwm.onnx --data data/quad-healthy --out reports/quad-x-pwm-noifb-healthy --no-plots; }
data_hexa_real() {  # hexa-X on the realistic simulator, as data_quad for quad-X
  realistic_parts hexa-x h 700
  [ -f data/hexa-real/manifest.json ] || merge data/hexa-real data/parts/h-{calm,light,moderate,healthy-light,healthy-moderate}
  # 80 more healthy flights of the healthy parts' airframes (other flight seeds): the false alarms
  local h="--frame hexa-x --duration 60 --mission mix --airframes 10"
  gen_realistic data/parts/h-heldout-light $h --flights 40 --seed 706 --airframe-seed 74 --faults none --wind light
  gen_realistic data/parts/h-heldout-moderate $h --flights 40 --seed 707 --airframe-seed 75 --faults none --wind moderate
  [ -f data/hexa-real-healthy/manifest.json ] || merge data/hexa-real-healthy data/parts/h-heldout-{light,moderate}
}
hexa_real() {  # the quad-X recipe on data/hexa-real, its alert levels chosen on the validation
  # flights and data/hexa-real-valhealthy: models/realistic/hexa-x-rpm.onnx, the daemon's model
  # for a hexa-X flight with ESC rpm noisier than the shipped hexa-X models' (monitor.model.noise),
  # and models/experimental/hexa-x-pwm{,-inflight}.onnx (at a level quiet for the healthy hours
  # they name no validation fault: not served, docs/frames.md)
  data_hexa_real; hexa_real_valhealthy
  local m=models/experimental r
  for r in hexa-x-pwm hexa-x-pwm-inflight hexa-x-rpm; do
    [ -f "runs/$r-real/baseline.json" ] || $FIT --data data/hexa-real --out "runs/$r-real" --config "training/configs/$r-realistic.yaml"
  done
  # the RPM network with the layout's mirror (training.symmetry): its validation MSE only
  [ -f runs/hexa-x-rpm-real-mirror/baseline.json ] || $FIT --data data/hexa-real --out runs/hexa-x-rpm-real-mirror \
    --config training/configs/hexa-x-rpm-realistic-mirror.yaml
  # the RPM network reading its rotor channels off the CG patterns (cg_free) or off every moment's
  # (moment_free): their validation MSE only
  for r in cgfree momentfree; do
    [ -f "runs/hexa-x-rpm-real-$r/baseline.json" ] || $FIT --data data/hexa-real --out "runs/hexa-x-rpm-real-$r" \
      --config "training/configs/hexa-x-rpm-realistic-$r.yaml"
  done
  levelled_pair hexa-x-pwm runs/hexa-x-pwm-real runs/hexa-x-pwm-inflight-real data/hexa-real $m hexa-x-pwm-real-pair \
    data/hexa-real-valhealthy
  $EVAL --model $m/hexa-x-pwm.onnx --in-flight-baseline auto --data data/hexa-real-healthy \
    --out reports/hexa-x-pwm-real-pair-healthy --no-plots
  m=models/realistic
  levelled_model hexa-x-rpm runs/hexa-x-rpm-real data/hexa-real $m hexa-x-rpm-real data/hexa-real-valhealthy
  $EVAL --model $m/hexa-x-rpm.onnx --data data/hexa-real-healthy --out reports/hexa-x-rpm-real-healthy --no-plots
  # the RPM network with a model for after the in-flight baseline (not shipped)
  rpm_pair hexa-x-rpm runs/hexa-x-rpm-real runs/hexa-x-rpm-inflight-real \
    training/configs/hexa-x-rpm-inflight-realistic.yaml data/hexa-real data/hexa-real-valhealthy \
    runs/hexa-rpm-pair-models hexa-x-rpm-real-pair data/hexa-real data/hexa-real-healthy
  noisefloor data/hexa-real hexa-x; }
data_hexa_real_xl() {  # data/hexa-real-xl: data/hexa-real plus 1080 training-only flights of 150
  # more drawn airframes (prefix hx-; the validation and test flights are data/hexa-real's)
  data_hexa_real
  xl_parts hexa-x h hx 771 171 data/hexa-real-xl
}
hexa_real_valhealthy() {  # 80 healthy hexa-X flights of the healthy parts' airframes, flight seeds
  # of their own: more healthy hours for the choice of alert levels, never a test set
  local h="--frame hexa-x --duration 60 --mission mix --airframes 10"
  gen_realistic data/parts/h-valhealthy-light $h --flights 40 --seed 708 --airframe-seed 74 --faults none --wind light
  gen_realistic data/parts/h-valhealthy-moderate $h --flights 40 --seed 709 --airframe-seed 75 --faults none --wind moderate
  [ -f data/hexa-real-valhealthy/manifest.json ] || merge data/hexa-real-valhealthy data/parts/h-valhealthy-{light,moderate}
}
hexa_real_xl() {  # docs/frames.md, "hexa-X on realistic held-out flights": the realistic hexa-X
  # RPM recipe on data/hexa-real-xl (runs/hexa-real-xl-models), its levels chosen on the
  # validation flights and data/hexa-real-valhealthy, scored on the test flights and on
  # data/hexa-real-healthy, as hexa_real levels and scores models/realistic/hexa-x-rpm.onnx (not
  # shipped: docs/frames.md)
  data_hexa_real_xl; hexa_real_valhealthy
  local m=runs/hexa-real-xl-models
  [ -f runs/hexa-x-rpm-realistic-xl/baseline.json ] || $FIT --data data/hexa-real-xl \
    --out runs/hexa-x-rpm-realistic-xl --config training/configs/hexa-x-rpm-realistic-xl.yaml
  mkdir -p $m
  levelled_model hexa-x-rpm runs/hexa-x-rpm-realistic-xl data/hexa-real-xl $m hexa-x-rpm-real-xl data/hexa-real-valhealthy
  $EVAL --model $m/hexa-x-rpm.onnx --data data/hexa-real-healthy --out reports/hexa-x-rpm-real-xl-healthy --no-plots; }
data_frame() {  # FRAME PREFIX SEED: FRAME on the realistic simulator as data_quad (data/FRAME), and
  # 80 more healthy flights of the healthy parts' airframes, other flight seeds (data/FRAME-healthy)
  local f=$1 p=$2 s=$3 a=$(( $3 / 10 ))
  local h="--frame $f --duration 60 --mission mix --airframes 10"
  realistic_parts "$f" "$p" "$s"
  [ -f "data/$f/manifest.json" ] || merge "data/$f" "data/parts/$p"-{calm,light,moderate,healthy-light,healthy-moderate}
  gen_realistic "data/parts/$p-heldout-light" $h --flights 40 --seed $((s + 6)) --airframe-seed $((a + 4)) --faults none --wind light
  gen_realistic "data/parts/$p-heldout-moderate" $h --flights 40 --seed $((s + 7)) --airframe-seed $((a + 5)) --faults none --wind moderate
  [ -f "data/$f-healthy/manifest.json" ] || merge "data/$f-healthy" "data/parts/$p-heldout"-{light,moderate}
  # and 80 more for the choice of the alert levels alone (data/FRAME-valhealthy, never a test set)
  gen_realistic "data/parts/$p-valhealthy-light" $h --flights 40 --seed $((s + 8)) --airframe-seed $((a + 4)) --faults none --wind light
  gen_realistic "data/parts/$p-valhealthy-moderate" $h --flights 40 --seed $((s + 9)) --airframe-seed $((a + 5)) --faults none --wind moderate
  [ -f "data/$f-valhealthy/manifest.json" ] || merge "data/$f-valhealthy" "data/parts/$p-valhealthy"-{light,moderate}
}
frame_pair() {  # FRAME PREFIX SEED: models/experimental/FRAME-pwm.onnx and FRAME-pwm-inflight.onnx,
  # the quad-X recipe on data/FRAME (training/configs/FRAME-pwm*.yaml), their alert levels chosen
  # on its validation flights and data/FRAME-valhealthy, scored on its test flights and on
  # data/FRAME-healthy
  local f=$1 r m=models/experimental
  data_frame "$@"
  for r in "$f-pwm" "$f-pwm-inflight"; do
    [ -f "runs/$r/baseline.json" ] || $FIT --data "data/$f" --out "runs/$r" --config "training/configs/$r.yaml"
  done
  levelled_pair "$f-pwm" "runs/$f-pwm" "runs/$f-pwm-inflight" "data/$f" $m "$f-pwm-pair" "data/$f-valhealthy"
  $EVAL --model "$m/$f-pwm.onnx" --in-flight-model "$m/$f-pwm-inflight.onnx" --in-flight-baseline auto \
    --data "data/$f-healthy" --out "reports/$f-pwm-pair-healthy" --no-plots
  frame_rpm "$f"; }
frame_rpm() {  # FRAME: models/experimental/FRAME-rpm.onnx, the same recipe on the same flights' ESC
  # rpm (training/configs/FRAME-rpm.yaml), its alert levels chosen as the pair's, scored alike
  local f=$1 m=models/experimental
  [ -f "runs/$f-rpm/baseline.json" ] || $FIT --data "data/$f" --out "runs/$f-rpm" --config "training/configs/$f-rpm.yaml"
  levelled_model "$f-rpm" "runs/$f-rpm" "data/$f" $m "$f-rpm" "data/$f-valhealthy"
  $EVAL --model "$m/$f-rpm.onnx" --data "data/$f-healthy" --out "reports/$f-rpm-healthy" --no-plots; }
hexa_plus_xl() {  # docs/frames.md: hexa-plus-rpm.yaml's recipe on four times the flights
  # (data/hexa-plus-xl: data/hexa-plus and 1080 training-only flights of 150 more airframes,
  # prefix hpx-), levelled and scored as frame_rpm's (runs/hexa-plus-xl-models: not shipped)
  data_frame hexa-plus hp 800
  local m=runs/hexa-plus-xl-models
  xl_parts hexa-plus hp hpx 861 181 data/hexa-plus-xl
  [ -f runs/hexa-plus-rpm-xl/baseline.json ] || $FIT --data data/hexa-plus-xl --out runs/hexa-plus-rpm-xl \
    --config training/configs/hexa-plus-rpm-xl.yaml
  mkdir -p $m
  levelled_model hexa-plus-rpm runs/hexa-plus-rpm-xl data/hexa-plus-xl $m hexa-plus-rpm-xl data/hexa-plus-valhealthy
  $EVAL --model $m/hexa-plus-rpm.onnx --data data/hexa-plus-healthy --out reports/hexa-plus-rpm-xl-healthy --no-plots; }
frame() {  # FRAME: frame_pair with the frame's part prefix and seeds
  case $1 in
    hexa-plus) frame_pair hexa-plus hp 800 ;;
    octa-x) frame_pair octa-x ox 900 ;;
    octa-quad-x) frame_pair octa-quad-x oqx 1000 ;;
  esac; }
frames() {  # models/experimental/{hexa-plus,octa-x,octa-quad-x}-{pwm*,rpm}.onnx: the quad-X recipe for the other frames
  local f
  for f in hexa-plus octa-x octa-quad-x; do frame "$f"; done; }
multi_data() {  # data/multi-train (one, two and three damaged rotors) and the held-out sets of
  # the shipped model's figures (data/multi/double, triple, healthy)
  local g="--frame hexa-x --mission mix --duration 60"
  gen data/parts/m-single $g --faults single --onset random --wind light --flights "$(n 90)" --seed 401
  gen data/parts/m-double $g --faults double --onset random --wind light --flights "$(n 100)" --seed 402
  gen data/parts/m-triple $g --faults triple --onset random --wind moderate --flights "$(n 100)" --seed 403
  gen data/parts/m-start $g --faults double --onset start --wind calm --flights "$(n 40)" --seed 404
  gen data/parts/m-healthy $g --faults none --wind light --flights "$(n 40)" --seed 405
  [ -f data/multi-train/manifest.json ] || merge data/multi-train data/parts/m-{single,double,triple,start,healthy}
  # more flights of the same kinds for the shipped model (data/multi-train-xl, data/multi-train-xxl)
  gen data/parts/m2-double $g --faults double --onset random --wind light --flights "$(n 200)" --seed 411
  gen data/parts/m2-triple $g --faults triple --onset random --wind moderate --flights "$(n 200)" --seed 412
  gen data/parts/m2-start $g --faults triple --onset start --wind calm --flights "$(n 80)" --seed 413
  gen data/parts/m2-single $g --faults single --onset random --wind light --flights "$(n 60)" --seed 414
  gen data/parts/m3-double $g --faults double --onset random --wind moderate --flights "$(n 300)" --seed 421
  gen data/parts/m3-triple $g --faults triple --onset random --wind light --flights "$(n 400)" --seed 422
  gen data/parts/m3-start $g --faults double --onset start --wind light --flights "$(n 100)" --seed 423
  gen data/parts/m3-healthy $g --faults none --wind moderate --flights "$(n 40)" --seed 424
  [ -f data/multi-train-xl/manifest.json ] || merge data/multi-train-xl \
    data/parts/m-{single,double,triple,start,healthy} data/parts/m2-{double,triple,start,single}
  [ -f data/multi-train-xxl/manifest.json ] || merge data/multi-train-xxl \
    data/parts/m-{single,double,triple,start,healthy} data/parts/m2-{double,triple,start,single} \
    data/parts/m3-{double,triple,start,healthy}
  local h="$g --wind light --onset start"
  gen data/multi/double $h --faults double --flights 30 --seed 31
  gen data/multi/triple $h --faults triple --flights 30 --seed 32
  gen data/multi/healthy $g --wind light --faults none --flights 80 --seed 36
  gen data/multi/paper-sim --preset paper-sim --flights 60 --seed 34
  # healthy flights for the motor-output model's gate level alone (training.severallevel --healthy)
  gen data/multi-valhealthy $g --wind light --faults none --flights 80 --seed 406
}
multi() {  # docs/multi-fault.md: hexa-X RPM models for several damaged rotors on 370, 910 and 1,750
  # flights (runs/hexa-x-rpm-multi, -multi-xl, -multi-xxl), scored by benchmarks/eval_multi_damage.py
  # on the held-out sets; the one on 1,750 flights shipped beside hexa-x-rpm
  multi_data
  local run set
  for run in multi multi-xl multi-xxl; do
    [ -f "runs/hexa-x-rpm-$run/baseline.json" ] || $FIT --data "data/${run/multi/multi-train}" \
      --out "runs/hexa-x-rpm-$run" --config "training/configs/hexa-x-rpm-$run.yaml"
    "$BIN/fdi-train" export "runs/hexa-x-rpm-$run" --out "runs/hexa-x-rpm-$run/model.onnx" --name "hexa-x-rpm-$run"
    for set in double triple healthy paper-sim; do
      "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --model "runs/hexa-x-rpm-$run/model.onnx" \
        --out "reports/$run-model-$set.json"
    done
    $EVAL --model "runs/hexa-x-rpm-$run/model.onnx" --data data/realism-exp-off --several-model none \
      --out "reports/$run-model-paper-exp" --no-plots
  done
  # a wider network on the same flights and split: its best validation MSE only (not shipped)
  [ -f runs/hexa-x-rpm-multi-xxl-w96/baseline.json ] || $FIT --data data/multi-train-xxl \
    --out runs/hexa-x-rpm-multi-xxl-w96 --config training/configs/hexa-x-rpm-multi-xxl-w96.yaml
  # the 1,750-flight recipe once more from another initialisation, and the two averaged in one
  # network (fdi-train ensemble), scored alone and as the pair: not shipped (docs/multi-fault.md)
  local ens=runs/hexa-x-rpm-multi-xxl-ens2
  [ -f runs/hexa-x-rpm-multi-xxl-s2/baseline.json ] || $FIT --data data/multi-train-xxl \
    --out runs/hexa-x-rpm-multi-xxl-s2 --config training/configs/hexa-x-rpm-multi-xxl-s2.yaml
  [ -f $ens/ckpt.pt ] || "$BIN/fdi-train" ensemble runs/hexa-x-rpm-multi-xxl runs/hexa-x-rpm-multi-xxl-s2 --out $ens
  "$BIN/fdi-train" export $ens --out $ens/model.onnx --name hexa-x-rpm-multi-xxl-ens2
  for set in double triple healthy paper-sim; do
    "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --model $ens/model.onnx \
      --out "reports/multi-xxl-ens2-model-$set.json"
  done
  $EVAL --model $ens/model.onnx --data data/realism-exp-off --several-model none \
    --out reports/multi-xxl-ens2-model-paper-exp --no-plots
  "$BIN/fdi-train" export $ens --out $ens/several.onnx --name hexa-x-rpm-several
  "$BIN/python" -m training.severallevel --model $ens/several.onnx --data data/multi-train-xxl \
    --out reports/multi-xxl-ens2-level.json --apply
  for set in double triple healthy; do
    "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --several $ens/several.onnx \
      --out "reports/multi-xxl-ens2-several-$set.json"
  done
  # the 1,750-flight recipe with the training windows read through the hexa-X layout's
  # symmetries (training.symmetry: all six, and the mirror alone): chosen against the shipped
  # network on the validation flights as the pair, scored alone held out; not shipped
  local sym=runs/hexa-x-rpm-multi-xxl-sym-all
  for run in sym-all sym-mirror; do
    [ -f "runs/hexa-x-rpm-multi-xxl-$run/baseline.json" ] || $FIT --data data/multi-train-xxl \
      --out "runs/hexa-x-rpm-multi-xxl-$run" --config "training/configs/hexa-x-rpm-multi-xxl-$run.yaml"
  done
  "$BIN/fdi-train" export $sym --out $sym/model.onnx --name hexa-x-rpm-multi-xxl-sym-all
  for set in double triple; do
    "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --model $sym/model.onnx \
      --out "reports/multi-xxl-sym-all-model-$set.json"
  done
  "$BIN/fdi-train" export $sym --out $sym/several.onnx --name hexa-x-rpm-several
  "$BIN/python" -m training.severallevel --model $sym/several.onnx --data data/multi-train-xxl \
    --beside models/hexa-x-rpm.onnx --out docs/results/several/hexa-x-rpm-multi-xxl-sym-all.json --apply
  "$BIN/python" benchmarks/eval_several_validation.py --data data/multi-train-xxl \
    --several models/hexa-x-rpm-several.onnx $sym/several.onnx \
    --out benchmarks/results/eval_several_validation_symmetry.json
  # shipped beside hexa-x-rpm (monitor.model.several): its gate level chosen on its validation
  # flights, then the held-out sets judged by the pair as the daemon runs it
  "$BIN/fdi-train" export runs/hexa-x-rpm-multi-xxl --out models/hexa-x-rpm-several.onnx --name hexa-x-rpm-several
  # the pair with the single network and with the averaged networks, each at its quiet level, on
  # their validation flights
  "$BIN/python" -m training.severallevel --model models/hexa-x-rpm-several.onnx --data data/multi-train-xxl \
    --out reports/several-quiet-level.json --apply
  "$BIN/python" benchmarks/eval_several_validation.py --data data/multi-train-xxl \
    --several models/hexa-x-rpm-several.onnx $ens/several.onnx --out benchmarks/results/eval_several_validation.json
  # the level shipped: the one the pair sizes best with beside hexa-x-rpm
  "$BIN/python" -m training.severallevel --model models/hexa-x-rpm-several.onnx --data data/multi-train-xxl \
    --beside models/hexa-x-rpm.onnx --out docs/results/several/hexa-x-rpm-several.json --apply
  for set in double triple healthy; do
    "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --several models/hexa-x-rpm-several.onnx \
      --out "reports/several-$set.json"
  done
  "$BIN/python" benchmarks/eval_multi_damage.py data/realism-exp-off --several models/hexa-x-rpm-several.onnx \
    --out reports/several-single.json
  local d
  gen data/realism-exp-off --preset paper-experiment --flights 1 --seed 4242
  gen_realistic data/realism-healthy $MIX --flights "$(n 80)" --seed 4243 --faults none --wind calm
  for d in realism-exp-off main realism-healthy; do
    $EVAL --model models/hexa-x-rpm.onnx --data "data/$d" --several-model auto --out "reports/several-$d-gated" --no-plots
  done; }
multi_pwm() {  # docs/multi-fault.md "Motor outputs": the several-rotor recipe from the motor outputs
  # on 370 and 1,750 flights (runs/hexa-x-pwm-multi, -multi-xxl), judged beside the daemon's
  # motor-output pair; the 1,750-flight one shipped as models/hexa-x-pwm-several.onnx
  multi_data
  local r run set
  for run in multi multi-xxl; do
    r=runs/hexa-x-pwm-$run
    [ -f $r/baseline.json ] || $FIT --data "data/${run/multi/multi-train}" --out $r --config "training/configs/hexa-x-pwm-$run.yaml"
  done
  r=runs/hexa-x-pwm-multi
  "$BIN/fdi-train" export $r --out $r/several.onnx --name hexa-x-pwm-several
  "$BIN/python" -m training.severallevel --model $r/several.onnx --data data/multi-train \
    --healthy data/multi-valhealthy --out docs/results/several/hexa-x-pwm-multi-several.json --apply
  "$BIN/fdi-train" export runs/hexa-x-pwm-multi-xxl --out models/hexa-x-pwm-several.onnx --name hexa-x-pwm-several
  "$BIN/python" -m training.severallevel --model models/hexa-x-pwm-several.onnx --data data/multi-train-xxl \
    --healthy data/multi-valhealthy --beside models/hexa-x-pwm.onnx \
    --out docs/results/several/hexa-x-pwm-several.json --apply
  for set in double triple healthy; do
    "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --model models/hexa-x-pwm.onnx \
      --in-flight models/hexa-x-pwm-inflight.onnx --several $r/several.onnx --out "benchmarks/results/eval_multi_damage_pwm_multi_model_$set.json"
    "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --model models/hexa-x-pwm.onnx \
      --in-flight models/hexa-x-pwm-inflight.onnx --several models/hexa-x-pwm-several.onnx --out "benchmarks/results/eval_multi_damage_pwm_$set.json"
    "$BIN/python" benchmarks/eval_multi_damage.py "data/multi/$set" --model models/hexa-x-pwm.onnx \
      --in-flight models/hexa-x-pwm-inflight.onnx --out "benchmarks/results/eval_multi_damage_pwm_${set}_alone.json"
  done
  # single faults and realistic healthy flights, the pair as the daemon runs it (the several-rotor
  # model picked beside it) against the pair alone
  local pair=(--in-flight-baseline auto --in-flight-model models/hexa-x-pwm-inflight.onnx --no-plots)
  $EVAL --model models/hexa-x-pwm.onnx --data data/main-wide --out reports/several-pwm-test "${pair[@]}" --several-model auto
  for set in realism-exp-off realism-healthy; do
    for sev in auto none; do
      $EVAL --model models/hexa-x-pwm.onnx --data "data/$set" --out "reports/several-pwm-$set-$sev" "${pair[@]}" \
        --several-model $sev --noise-margin 0
    done
  done; }
shared() {  # docs/frames.md "One network for every frame": the shared network (training.model.RotorShared)
  # against a per-frame compact network of the same width on one hexa-X data set, then the shared
  # one exported for quad-X and hexa-plus (never trained on them) and scored there
  local g="--mission mix --duration 60" f
  gen data/parts/s-hexa-a $g --frame hexa-x --faults single --onset random --wind light --flights "$(n 120)" --seed 501 --airframes 20 --airframe-seed 51
  gen data/parts/s-hexa-b $g --frame hexa-x --faults single --onset random --wind moderate --flights "$(n 100)" --seed 502 --airframes 20 --airframe-seed 52
  gen data/parts/s-hexa-h $g --frame hexa-x --faults none --wind light --flights "$(n 40)" --seed 503 --airframes 20 --airframe-seed 53
  [ -f data/shared-hexa/manifest.json ] || merge data/shared-hexa data/parts/s-hexa-{a,b,h}
  gen data/shared-quad $g --frame quad-x --faults single --onset random --wind light --flights 60 --seed 504 --airframes 10 --airframe-seed 54
  gen data/shared-hexa-plus $g --frame hexa-plus --faults single --onset random --wind light --flights 60 --seed 505 --airframes 10 --airframe-seed 55
  for f in shared-rpm shared-rpm-compact; do fit_eval "$f" data/shared-hexa "training/configs/$f.yaml" data/shared-hexa --no-plots; done
  for f in quad:quad-x hexa-plus:hexa-plus; do
    "$BIN/fdi-train" export runs/shared-rpm --out "runs/shared-rpm/${f#*:}-rpm.onnx" --name "shared-rpm-${f#*:}" --frame "${f#*:}"
    $EVAL --model "runs/shared-rpm/${f#*:}-rpm.onnx" --data "data/shared-${f%%:*}" --out "reports/shared-rpm-${f#*:}" --no-plots
  done; }
realflights() {  # docs/real-flights.md, real vehicles: the rrc, andy and discuss logs (../shared)
  "$BIN/python" -m training.realflights --logs ../shared/data/real_logs --models models --out docs/real-flights.md; }

case "${1:-all}" in
  data) data_xl; data_heldout; data_c; data_d; data_e; data_f ;;
  rpm) rpm ;; pwm) pwm ;; pwm-inflight) pwm_inflight ;;
  shipped) shipped ;;
  a) proto_a ;; b) proto_b ;; c) proto_c ;; d) proto_d ;; e) proto_e ;; f) proto_f ;;
  real) real ;;
  quad-data) data_quad ;;
  quad) quad; quad_healthy ;;
  quad-healthy) quad_healthy ;;
  quad-rpm) quad_rpm ;;
  quad-xl-data) data_quad_xl; quad_valhealthy; quad_healthy_data ;;
  quad-xl) quad_xl ;;
  quad-f) quad_f ;;
  quad-limits) quad_limits ;;
  hexa-f) hexa_f ;;
  multi-data) multi_data ;;
  multi) multi ;;
  multi-pwm) multi_pwm ;;
  shared) shared ;;
  hexa-real-data) data_hexa_real ;;
  hexa-plus|octa-x|octa-quad-x) frame "$1" ;;
  frames) frames ;;
  hexa-plus-xl) hexa_plus_xl ;;
  hexa-real) hexa_real ;;
  realism) realism ;;
  effects) effects ;;
  rpm-inflight) rpm_inflight ;;
  noise) noise ;;
  hexa-real-xl) hexa_real_xl ;;
  realflights) realflights ;;
  all) rpm; pwm; pwm_inflight; quad; quad_healthy; quad_rpm; quad_xl; quad_f; quad_limits; hexa_real; hexa_f; frames; shipped; realism; effects; rpm_inflight; proto_a; proto_b; proto_c; proto_d; proto_e; proto_f; multi; multi_pwm; real; realflights ;;
  *) echo "usage: $0 data|rpm|pwm|pwm-inflight|quad-data|quad|quad-healthy|quad-rpm|quad-xl-data|quad-xl|quad-f|quad-limits|hexa-f|hexa-real|hexa-plus|octa-x|octa-quad-x|frames|hexa-plus-xl|multi-data|multi|multi-pwm|shared|shipped|realism|effects|rpm-inflight|noise|hexa-real-xl|a|b|c|d|e|f|real|realflights|all" >&2; exit 2 ;;
esac
