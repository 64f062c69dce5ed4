"""Training end to end on tiny real logs: overfit one batch, fit + resume, export parity with
onnxruntime, evaluate's metrics and its refusal of a model that does not fit the data."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from conftest import tiny_config

from monitor.errors import ConfigError, FdiError, ModelError
from monitor.model.infer import Model
from training.evaluate import METRIC_KEYS, evaluate
from training.export import export_run, to_onnx
from training.fixtures import make_test_model
from training.model import (
    Ensemble,
    FusedCompact,
    FusedEnsemble,
    build_model,
    cg_basis,
    count_parameters,
    flops,
    fused,
    model_args,
)
from training.train import TrainConfig, fit, load_run, training_device

ROTORS = list(range(12, 18))


@pytest.fixture(autouse=True)
def one_torch_thread() -> Iterator[None]:
    """One intra-op thread: on a loaded 2-core machine more threads only wait for each other."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_compact_overfits_one_batch() -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    x = torch.from_numpy(rng.normal(size=(32, 100, 18)).astype(np.float32))
    y = torch.from_numpy(rng.uniform(0, 2, size=(32, 6)).astype(np.float32))
    model = build_model("compact", model_args("compact", 100, 18, 6, ROTORS))
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        mean, _ = model(x)
        loss = torch.mean((mean - y) ** 2)
        first = loss.item() if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < first / 20


def test_paper_network_matches_paper_size() -> None:
    model = build_model("paper", model_args("paper", 100, 18, 6, ROTORS))
    assert 7.0e6 < count_parameters(model) < 7.4e6  # PAPER.md: about 7.2 M parameters
    assert 5.5e7 < flops(model, 100, 18) < 6.0e7  # and about 57 M multiply-adds
    compact = build_model("compact", model_args("compact", 100, 18, 6, ROTORS))
    assert flops(compact, 100, 18) * 50 < flops(model, 100, 18)


SHIPPED_EXTRA = {
    "feature_index": [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17],
    "rotor_offset": 4500.0,
    "rotor_scale": 400.0,
    "width": 16,
    "hidden": 24,
}


CG_FREE_EXTRA = SHIPPED_EXTRA | {
    "feature_index": [3, 4, 6, 7, 8, 9, 10, 11],
    "cg_basis": cg_basis("hexa-x"),
}


@pytest.mark.parametrize(
    "arch, extra",
    [
        ("compact", {}),
        ("compact", SHIPPED_EXTRA),
        ("compact", CG_FREE_EXTRA),
        ("paper", {}),
        ("ensemble", SHIPPED_EXTRA),
        ("ensemble", CG_FREE_EXTRA),
        ("ensemble", SHIPPED_EXTRA | {"mixed": True}),
    ],
    ids=[
        "compact",
        "compact-shares",
        "compact-cg-free",
        "paper",
        "ensemble",
        "ensemble-cg-free",
        "ensemble-mixed-widths",
    ],
)
def test_export_parity_onnxruntime(arch: str, extra: dict[str, Any]) -> None:
    """The exported graph (the fused inference form of ``compact``; of an ensemble of members of
    one shape, ``FusedEnsemble``, else each member fused alone) against the PyTorch network as
    trained, batch norm statistics included."""
    import onnxruntime as ort

    torch.manual_seed(1)
    if arch == "ensemble":
        extra = dict(extra)
        mixed = extra.pop("mixed", False)
        member = {"arch": "compact", "args": model_args("compact", 100, 18, 6, ROTORS, extra)}
        other = dict(member, args=model_args("compact", 100, 18, 6, ROTORS, extra | {"width": 32}))
        model = build_model("ensemble", {"members": [member, other if mixed else member, member]})
        inference = fused(model)
        if mixed:  # members of two shapes cannot stand side by side: each is fused alone
            assert isinstance(inference, Ensemble)
            assert all(isinstance(m, FusedCompact) for m in inference.members)
        else:
            assert isinstance(inference, FusedEnsemble) and inference.k == 3
    else:
        model = build_model(arch, model_args(arch, 100, 18, 6, ROTORS, extra))
    with torch.no_grad():  # batch norm statistics that are not the identity
        model.train()
        for _ in range(3):
            model(torch.randn(32, 100, 18) * 2.0 + 0.5)
    model.eval()
    proto = to_onnx(model, 100, 18)
    sess = ort.InferenceSession(proto.SerializeToString(), providers=["CPUExecutionProvider"])
    x = np.random.default_rng(2).normal(size=(100, 100, 18)).astype(np.float32)
    with torch.no_grad():
        mean, log_var = model(torch.from_numpy(x))
    got_mean, got_lv = sess.run(["mean", "log_var"], {"x": x})
    np.testing.assert_allclose(got_mean, mean.numpy(), atol=1e-5, rtol=0)
    np.testing.assert_allclose(got_lv, log_var.numpy(), atol=1e-5, rtol=0)


def test_fit_resume_export_evaluate(flights_dir: Path, tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    cfg = TrainConfig(model="compact", epochs=2, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, run_dir, cfg, progress=False)
    first = json.loads((run_dir / "history.json").read_text())
    assert [h["epoch"] for h in first] == [1, 2]
    assert (run_dir / "loss.png").stat().st_size > 1000 and (run_dir / "baseline.json").is_file()
    cfg3 = TrainConfig(model="compact", epochs=3, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    run = fit(flights_dir, run_dir, cfg3, progress=False)  # resumes at epoch 2
    hist = json.loads((run_dir / "history.json").read_text())
    assert [h["epoch"] for h in hist] == [1, 2, 3] and hist[:2] == first
    assert run.interval_gain > 0 and len(run.baseline_share) == 6

    onnx_path = export_run(run_dir, tmp_path / "models" / "hexa-x-rpm.onnx")
    model = Model.load(onnx_path)
    meta = model.meta
    assert (meta.frame, meta.rotor_channel, meta.rate_hz, meta.window) == ("hexa-x", "rpm", 10, 100)
    assert meta.arch == "compact" and meta.data_manifest_hash and len(meta.norm_offset) == 18
    # one window, one score: monitor.model.infer on raw windows == torch on normalised windows
    ds_x = np.random.default_rng(0).normal(5200, 50, (100, 100, 18)).astype(np.float32)
    z = (ds_x - np.asarray(meta.norm_offset, np.float32)) / np.asarray(meta.norm_scale, np.float32)
    with torch.no_grad():
        mean, _ = load_run(run_dir).model(torch.from_numpy(z))
    expect = np.clip(mean.numpy() * meta.output_scale, 0, 1)
    np.testing.assert_allclose(model.predict(ds_x).severity, expect, atol=1e-5)

    report = tmp_path / "report"
    m = evaluate(onnx_path, flights_dir, report, baseline=run_dir / "baseline.json", threads=1)
    assert tuple(json.loads((report / "metrics.json").read_text())) == METRIC_KEYS
    assert m["split"] == "flight" and m["n_flights"] == 3  # only the held-out flights
    # an all-zero predictor on the same windows, beside the model's figures
    floor = m["zero_floor"]
    assert len(floor["per_rotor_acc_1pt"]) == 6 and 0.0 <= floor["all_rotors_acc_1pt"] <= 100.0
    assert "all-zero predictor" in (report / "report.md").read_text()
    assert m["n_faults"] >= m["missed_faults"] >= 0 and m["healthy_flight_hours"] > 0
    assert len(m["per_rotor_acc_1pt"]) == 6 and len(m["isolation_confusion"]) == 7
    for png in (
        "damage_error",
        "confusion",
        "pred_vs_true",
        "error_by_severity",
        "detection_delay",
    ):
        assert (report / f"{png}.png").stat().st_size > 1000
    assert "ridge baseline" in (report / "report.md").read_text()
    boot = json.loads((report / "details.json").read_text())["flight_bootstrap"]
    assert boot["flights"] == 3 and len(boot["per_rotor_acc_1pt"]) == 6
    lo, hi = boot["all_rotors_acc_1pt"]
    assert lo <= m["all_rotors_acc_1pt"] <= hi
    assert "Flight bootstrap" in (report / "report.md").read_text()


def test_evaluate_random_split_scores_its_test_windows(flights_dir: Path, tmp_path: Path) -> None:
    """The paper's random window split: evaluate scores the split's own test windows, one by one,
    with the per-flight figures of their flights."""
    cfg = TrainConfig(
        model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1, split="random"
    )
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    onnx_path = export_run(tmp_path / "run", tmp_path / "m.onnx")
    m = evaluate(onnx_path, flights_dir, tmp_path / "report", plots=False, threads=1)
    details = json.loads((tmp_path / "report" / "details.json").read_text())
    assert m["split"] == "random" and details["smooth_s"] == 0.0
    assert details["flight_bootstrap"] is None
    names = {row["flight"] for rows in details["misses_by_flight"] for row in rows}
    assert names <= {p.stem for p in flights_dir.glob("*.bin")}


def test_evaluate_scores_only_test_flights_of_a_copy_of_the_training_data(
    flights_dir: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A copy of the model's data whose manifest differs (regenerated, merged anew, a new
    flight added) is not unseen data: its test flights and the new flight are scored, never the
    flights it trained or validated on, which are named."""
    from conftest import write_flight

    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    onnx_path = export_run(tmp_path / "run", tmp_path / "m.onnx")
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in flights_dir.iterdir():
        if p.suffix in (".bin", ".json"):
            (copy / p.name).symlink_to(p)
    (copy / "manifest.json").write_text('{"regenerated": true}')
    write_flight(copy, "new-healthy", 9001)
    meta = Model.load(onnx_path).meta
    test = set(meta.training["split"]["test_flights"])
    with caplog.at_level("WARNING", logger="training.evaluate"):
        m = evaluate(onnx_path, copy, tmp_path / "report", plots=False, threads=1)
    assert m["n_flights"] == len(test) + 1 == 4
    assert "9 flights it trained or validated on, left out" in caplog.text
    proof = json.loads((tmp_path / "report" / "details.json").read_text())["held_out_proof"]
    assert proof["check"] == "names and log SHA-256" and proof["scored_flights"] == 4
    assert proof["train_flights"] == len(meta.train_flights) > 0 and proof["left_out"] == 9
    assert "none of the 4 scored flights" in (tmp_path / "report" / "report.md").read_text()


def test_metadata_records_the_flights_trained_and_validated_on(
    flights_dir: Path, tmp_path: Path
) -> None:
    """The exported metadata names every flight the run trained or validated on, with the
    SHA-256 of its log; the test flights are neither."""
    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    meta = Model.load(export_run(tmp_path / "run", tmp_path / "m.onnx")).meta
    test = set(meta.training["split"]["test_flights"])
    assert len(meta.train_flights) + len(meta.val_flights) + len(test) == 12
    assert not (set(meta.train_flights) | set(meta.val_flights)) & test
    name, digest = next(iter(meta.train_flights.items()))
    assert digest == hashlib.sha256((flights_dir / f"{name}.bin").read_bytes()).hexdigest()
    # the sidecar holds the same record
    side = json.loads((tmp_path / "m.json").read_text())
    assert side["train_flights"] == dict(meta.train_flights)


def test_evaluate_refuses_flights_trained_or_validated_on(
    flights_dir: Path, tmp_path: Path
) -> None:
    """A folder of other flights that holds one the model trained on (by name), or a training
    flight's log under another name (by hash), is refused, naming the flight."""
    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    onnx_path = export_run(tmp_path / "run", tmp_path / "m.onnx")
    meta = Model.load(onnx_path).meta
    test = set(meta.training["split"]["test_flights"])
    other = tmp_path / "other"
    other.mkdir()
    for p in sorted(flights_dir.glob("*.bin")):
        if p.stem not in test:
            for q in (p, p.with_suffix(".json")):
                (other / q.name).symlink_to(q)
    trained = sorted(meta.train_flights)[0]
    with pytest.raises(FdiError, match=f"not held out from m: .*{trained} \\(trained on\\)"):
        evaluate(onnx_path, other, tmp_path / "r1", plots=False, threads=1)
    # one training flight's log, renamed, among new flights
    from conftest import write_flight

    renamed = tmp_path / "renamed"
    renamed.mkdir()
    for i in range(3):
        write_flight(renamed, f"new{i}", 7000 + i, (i + 1, 0.1, 12.0) if i else None)
    shutil.copyfile(flights_dir / f"{trained}.bin", renamed / "fresh.bin")
    shutil.copyfile(flights_dir / f"{trained}.json", renamed / "fresh.json")
    with pytest.raises(
        FdiError, match=f"1 of the 4 flights .*fresh \\(trained on, the log of {trained}\\)"
    ):
        evaluate(onnx_path, renamed, tmp_path / "r2", plots=False, threads=1)
    # new flights only: every one of them scored
    (renamed / "fresh.bin").unlink()
    (renamed / "fresh.json").unlink()
    m = evaluate(onnx_path, renamed, tmp_path / "r3", plots=False, threads=1)
    assert m["n_flights"] == 3


def test_evaluate_refuses_mismatched_model(flights_dir: Path, tmp_path: Path) -> None:
    quad = make_test_model(tmp_path / "quad.onnx", frame="quad-x", rotor_count=4)
    with pytest.raises(ModelError, match="frame is 'hexa-x', the model is for 'quad-x'"):
        evaluate(quad, flights_dir, tmp_path / "r1", plots=False)
    # the CLI turns it into one line and exit code 2
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "training",
            "evaluate",
            "--model",
            str(quad),
            "--data",
            str(flights_dir),
            "--out",
            str(tmp_path / "r2"),
            "--no-plots",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("fdi-train: error: model")


def test_rpm_model_refuses_log_without_rpm(tmp_path: Path) -> None:
    from conftest import fake_trace  # noqa: I001  (tests/training/conftest.py)
    from sitl.dflog import write_log
    from sitl.labels import label_path, make_label, write_label

    data = tmp_path / "pwm_only"
    data.mkdir()
    tr = fake_trace(5)
    tr.esc_rpm[:] = 0.0
    write_log(tr, data / "f.bin")
    write_label(
        label_path(data / "f.bin"),
        make_label(
            frame="hexa-x", faults=[], seed=5, mission="hover", wind="calm", airframe={"id": "0"}
        ),
    )
    rpm_model = make_test_model(tmp_path / "rpm.onnx")
    with pytest.raises(ModelError, match="rotor channel is 'pwm', the model needs 'rpm'"):
        evaluate(rpm_model, data, tmp_path / "r", plots=False)
    pwm_model = make_test_model(tmp_path / "pwm.onnx", rotor_channel="pwm")
    m = evaluate(pwm_model, data, tmp_path / "r3", plots=False)
    assert m["n_flights"] == 1 and m["healthy_false_alarm_per_hour"] == 0.0


def test_ensemble_of_runs_one_graph(flights_dir: Path, tmp_path: Path) -> None:
    import onnxruntime as ort

    from monitor.errors import FdiError
    from training.ensemble import build_ensemble

    three = [tmp_path / f"m{i}" for i in range(3)]
    for i, r in enumerate(three):
        fit(flights_dir, r, tiny_config(init_seed=i + 1), progress=False)
    runs = three[:2]
    a, b = load_run(runs[0]), load_run(runs[1])
    assert a.split == b.split and a.norm_offset == b.norm_offset  # init_seed keeps the split
    wa, wb = (r.model.state_dict()["conv.0.weight"] for r in (a, b))
    assert not torch.equal(wa, wb)  # ... and changes the initialisation
    scores = build_ensemble(runs, tmp_path / "ens")
    assert set(scores["members"]) == {str(r) for r in runs} and scores["interval_gain"] > 0
    ens = load_run(tmp_path / "ens")
    assert ens.arch == "ensemble" and (tmp_path / "ens" / "baseline.json").is_file()
    x = np.random.default_rng(3).normal(size=(100, 100, 18)).astype(np.float32)
    with torch.no_grad():
        ma, la = a.model(torch.from_numpy(x))
        mb, lb = b.model(torch.from_numpy(x))
        mean, log_var = ens.model(torch.from_numpy(x))
    np.testing.assert_allclose(mean.numpy(), (ma.numpy() + mb.numpy()) / 2, atol=1e-5)
    spread = ((ma - mb) ** 2).numpy() / 4  # the mixture's variance >= the spread of its means
    assert np.all(np.exp(log_var.numpy()) >= spread - 1e-6)
    path = export_run(tmp_path / "ens", tmp_path / "ens.onnx")
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got_mean, got_lv = sess.run(["mean", "log_var"], {"x": x})
    np.testing.assert_allclose(got_mean, mean.numpy(), atol=1e-5, rtol=0)
    np.testing.assert_allclose(got_lv, log_var.numpy(), atol=1e-5, rtol=0)
    assert Model.load(path).meta.arch == "ensemble"
    # --members 2 of three runs: the pair whose average has the lowest validation MSE
    chosen = build_ensemble(three, tmp_path / "ens-best", keep=2)["choice"]
    assert len(chosen["val_mse"]) == 3 and chosen["of"] == 3
    best = min(chosen["val_mse"], key=chosen["val_mse"].__getitem__)
    assert best == " + ".join(Path(k).name for k in chosen["kept"])
    assert len(load_run(tmp_path / "ens-best").model.members) == 2
    with pytest.raises(FdiError, match="between 2 and the 3 runs"):
        build_ensemble(three, tmp_path / "ens4", keep=4)
    # a member on another split is refused with a clear message
    fit(flights_dir, tmp_path / "other", tiny_config(seed=5), progress=False)
    with pytest.raises(FdiError, match="differ in"):
        build_ensemble([runs[0], tmp_path / "other"], tmp_path / "ens2")


def test_export_flushes_subnormal_weights() -> None:
    import onnx.numpy_helper

    model = build_model("compact", model_args("compact", 100, 18, 6, ROTORS)).eval()
    with torch.no_grad():
        model.state_dict()["conv.0.weight"][0, 0, :3] = 1e-40  # subnormal: slow on a CPU
        # normal weights that batch-norm folding turns subnormal (1e-20 * 1e-20 / sqrt(1 + eps))
        model.state_dict()["conv.3.weight"][1, :, :] = 1e-20
        model.state_dict()["conv.4.weight"][1] = 1e-20
    proto = to_onnx(model, 100, 18)
    names = [init.name for init in proto.graph.initializer]
    assert not any(n.startswith("rest.") for n in names), names  # batch norms folded
    for init in proto.graph.initializer:
        v = np.abs(onnx.numpy_helper.to_array(init))
        if v.dtype == np.float32:
            assert not np.any((v > 0) & (v < np.finfo(np.float32).tiny)), init.name


@pytest.mark.parametrize(
    "path",
    sorted((Path(__file__).parents[2] / "training" / "configs").glob("*.yaml")),
    ids=lambda p: p.name,
)
def test_committed_configs_load_and_build(path: Path) -> None:
    """Every committed training config parses (no unknown key) and builds its network, its
    features chosen by name."""
    from types import SimpleNamespace

    from training.train import network_args

    cfg = TrainConfig.from_file(path)
    # the data of the config's frame: an octa config reads rotor7 and rotor8
    n = 8 if "rotor8" in (cfg.model_extra or {}).get("features", ()) else 6
    names = "pn pe pd roll pitch yaw u v w p q r " + " ".join(f"rotor{i}" for i in range(1, n + 1))
    frame = "octa-x" if n == 8 else "hexa-x"
    ds = SimpleNamespace(
        feature_names=tuple(names.split()), meta={"rotor_channel": "rpm", "frame": frame}
    )
    f = 12 + n
    args = network_args(cfg, ds, [0.0] * f, [1.0] * f, list(range(12, f)))  # type: ignore[arg-type]
    if cfg.model == "compact":
        assert "features" in (cfg.model_extra or {}) and 5 not in args["feature_index"]  # no yaw
    model = build_model(cfg.model, args)
    mean, log_var = model(torch.zeros(2, cfg.window, f))
    assert mean.shape == log_var.shape == (2, n)


def test_features_are_chosen_by_name() -> None:
    with pytest.raises(ConfigError, match="choose features by name"):
        TrainConfig(model_extra={"feature_index": [3, 4]})
    from training.train import feature_columns

    assert feature_columns(["roll", "rotor1"], ("pn", "roll", "rotor1")) == [1, 2]
    with pytest.raises(ConfigError, match="no feature wind"):
        feature_columns(["roll", "wind"], ("pn", "roll", "rotor1"))


def test_column_runs_select_what_the_index_does() -> None:
    """``CompactCNN`` slices runs of consecutive columns instead of gathering them (cheaper in
    onnxruntime); the columns are the index's, in its order."""
    from training.model import _runs, _select

    index = [3, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17]
    assert _runs(index) == [(3, 5), (6, 18)]
    assert _runs([12, 13, 14, 15, 16, 17]) == [(12, 18)]
    assert _runs([5, 2, 3]) == [(5, 6), (2, 4)]
    x = torch.randn(2, 100, 18)
    for idx in (index, [5, 2, 3], [0]):
        assert torch.equal(_select(x, _runs(idx)), x.index_select(2, torch.tensor(idx)))


def test_training_device(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert training_device("auto") == torch.device("cpu")
    assert training_device("cpu") == torch.device("cpu")
    with pytest.raises(ConfigError, match="sees no CUDA device"):
        training_device("cuda")
    # it fails before any data is read
    with pytest.raises(ConfigError, match="sees no CUDA device"):
        fit(tmp_path / "absent", tmp_path / "run", TrainConfig(device="cuda"), progress=False)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert training_device("auto") == torch.device("cuda")  # CUDA first when present
    assert training_device("cpu") == torch.device("cpu")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("device: tpu\n")
    with pytest.raises(ConfigError, match="device must be one of"):
        TrainConfig.from_file(cfg)


def test_cg_free_network_is_blind_to_a_cg_shift() -> None:
    """A CG shift scales the rotor efforts by the pattern of the mixer's roll and pitch factors:
    the cg-free network's output barely moves, the plain one's does; the spin pattern of the
    same size moves it."""
    torch.manual_seed(3)
    basis = cg_basis("hexa-x")
    free = build_model("compact", model_args("compact", 100, 18, 6, ROTORS, CG_FREE_EXTRA)).eval()
    plain = build_model("compact", model_args("compact", 100, 18, 6, ROTORS, SHIPPED_EXTRA)).eval()
    x = torch.randn(8, 100, 18)

    def scaled(pattern: torch.Tensor) -> torch.Tensor:  # efforts (z * scale + offset) * exp(p)
        z = x.clone()
        effort = z[:, :, 12:] * 400.0 + 4500.0
        z[:, :, 12:] = (effort * torch.exp(pattern) - 4500.0) / 400.0
        return z

    cg = 0.03 * torch.tensor([r[0] + 0.5 * r[1] for r in basis])
    # the spin pattern (+1 CCW, -1 CW): what a blade-tip loss's torque asks, no CG shift's
    other = 0.03 * torch.tensor([-1.0, 1.0, -1.0, 1.0, 1.0, -1.0])
    with torch.no_grad():
        base_free, base_plain = free(x)[0], plain(x)[0]
        moved = {
            k: (m(scaled(p))[0] - b).abs().max().item()
            for k, m, p, b in (
                ("free-cg", free, cg, base_free),
                ("plain-cg", plain, cg, base_plain),
                ("free-other", free, other, base_free),
            )
        }
    assert moved["free-cg"] < 0.05 * moved["plain-cg"], moved
    assert moved["free-cg"] < 0.05 * moved["free-other"], moved
    with pytest.raises(ValueError, match="needs the data's frame"):
        model_args("compact", 100, 18, 6, ROTORS, {"cg_free": True})
    with pytest.raises(ValueError, match="rotor columns"):
        build_model(
            "compact",
            model_args("compact", 100, 18, 6, ROTORS, SHIPPED_EXTRA | {"cg_basis": basis}),
        )


def test_moment_free_network_is_blind_to_every_moment() -> None:
    """``moment_free`` projects the rotor channels off the yaw pattern too: the spin pattern
    that moves the cg-free network barely moves it, and one rotor alone still does."""
    torch.manual_seed(4)
    extra = {k: v for k, v in CG_FREE_EXTRA.items() if k != "cg_basis"} | {"moment_free": True}
    free = build_model("compact", model_args("compact", 100, 18, 6, ROTORS, extra, "hexa-x")).eval()
    x = torch.randn(8, 100, 18)

    def moved(pattern: list[float]) -> float:
        z = x.clone()
        effort = z[:, :, 12:] * 400.0 + 4500.0
        z[:, :, 12:] = (effort * torch.exp(0.03 * torch.tensor(pattern)) - 4500.0) / 400.0
        with torch.no_grad():
            return (free(z)[0] - free(x)[0]).abs().max().item()

    basis = cg_basis("hexa-x", yaw=True)
    assert len(basis[0]) == 3 and [r[:2] for r in basis] == cg_basis("hexa-x")
    spin = [r[2] for r in basis]
    one = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert moved(spin) < 0.05 * moved(one), (moved(spin), moved(one))
    assert moved([r[0] for r in basis]) < 0.05 * moved(one)
    with pytest.raises(ValueError, match="moment_free needs the data's frame"):
        model_args("compact", 100, 18, 6, ROTORS, {"moment_free": True})


def test_fit_cg_free_takes_the_frame_from_the_data(
    flights_dir: Path, tmp_path: Path, export_parity: Callable[..., None]
) -> None:
    """``cg_free: true`` in a config: the run's network gets the data's frame's CG patterns, and
    the exported graph (the projection folded into it) agrees with it."""
    cfg = tiny_config(
        model_extra={
            "cg_free": True,
            "width": 8,
            "hidden": 8,
            "features": ["roll", "pitch", "u", "v", "w", "p", "q", "r"],
        },
    )
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    run = load_run(tmp_path / "run")
    assert run.model.cg_free and torch.allclose(
        run.model.proj @ torch.tensor([r[0] for r in cg_basis("hexa-x")]), torch.zeros(6), atol=1e-6
    )
    export_parity(tmp_path / "run", export_run(tmp_path / "run", tmp_path / "m.onnx"), seed=4)


def test_evaluate_with_the_in_flight_baseline(flights_dir: Path, tmp_path: Path) -> None:
    """``in_flight_baseline``: each flight scored as the daemon with the option on publishes
    (``monitor.model.baseline.flight_published``, checked against the daemon in
    ``tests/monitor/test_daemon_replay.py``); the report says where it was learnt."""
    from monitor.model.baseline import BaselineConfig

    model = make_test_model(tmp_path / "hexa-x-rpm.onnx", gain=0.5)
    plain = evaluate(model, flights_dir, tmp_path / "plain", plots=False, threads=1)  # RPM: off
    cfg = BaselineConfig(enabled=True)
    m = evaluate(
        model, flights_dir, tmp_path / "ifb", plots=False, threads=1, in_flight_baseline=cfg
    )
    b = json.loads((tmp_path / "ifb" / "details.json").read_text())["in_flight_baseline"]
    assert b["enabled"] and b["steady_states"] == cfg.steady_states
    assert (
        b["flights_learnt"] + len(b["abandoned"]) + len(b["too_few_steady_states"])
        == m["n_flights"]
    )
    assert b["flights_learnt"] >= m["n_flights"] - 2
    assert "In-flight baseline" in (tmp_path / "ifb" / "report.md").read_text()
    assert (
        json.loads((tmp_path / "plain" / "details.json").read_text())["in_flight_baseline"] is None
    )
    assert m["n_windows"] == plain["n_windows"]
    assert m["per_rotor_mae_pt"] != plain["per_rotor_mae_pt"]  # judged calibrated after it


def test_fit_on_flights_calibrated_by_their_in_flight_baseline(
    flights_dir: Path, tmp_path: Path
) -> None:
    """``calibrate_flights``: each flight's own in-flight baseline (the daemon's rule, fed its
    windows in order) maps its windows onto equal rotor shares before training; the model says it
    reads calibrated windows (``baseline_share`` ones)."""
    from monitor.model.baseline import IN_FLIGHT_LIMITS
    from monitor.model.calibrate import effort_log_share, steady_mask
    from training.dataset import build_dataset
    from training.train import flight_baselines, load_windows

    ds = build_dataset(flights_dir, None, 10.0, 100, 10)
    names = ds.feature_names
    fc = flight_baselines(ds, ROTORS)
    assert len(fc) >= len(ds.flights) - 2
    k = next(iter(fc))
    idx = np.flatnonzero(ds.flight == k)
    x = load_windows(ds, idx, {}, ROTORS, fc)
    raw = np.asarray(ds.x[idx])
    steady = steady_mask(raw[0].astype(np.float64), names, IN_FLIGHT_LIMITS)
    spread = np.abs(effort_log_share(raw[0][steady][:30, ROTORS].astype(np.float64))).max()
    left = np.abs(effort_log_share(x[0][steady][:30, ROTORS].astype(np.float64))).max()
    assert spread > 3e-4 and left < 1e-5  # the states it learnt from: onto equal shares
    cfg = TrainConfig(model="compact", epochs=1, stride=10, threads=1, calibrate_flights=True)
    run = fit(flights_dir, tmp_path / "run", cfg, progress=False)
    assert run.baseline_share == [1.0] * 6


def test_evaluate_picks_the_model_for_after_the_baseline_as_the_daemon(
    flights_dir: Path, tmp_path: Path
) -> None:
    """Beside ``--model`` in its folder (the daemon's shipped pair), the model for after the
    in-flight baseline judges the flight once it is learnt; never as the model itself, and a
    given one without the baseline is an error."""
    from monitor.model.baseline import BaselineConfig

    d = tmp_path / "models"
    d.mkdir()
    model = make_test_model(d / "hexa-x-rpm.onnx", gain=0.5)
    after = make_test_model(
        d / "hexa-x-rpm-inflight.onnx", gain=0.5, bias=0.02, after_in_flight_baseline=True
    )
    on = BaselineConfig(enabled=True)
    m = evaluate(model, flights_dir, tmp_path / "r", plots=False, threads=1, in_flight_baseline=on)
    b = json.loads((tmp_path / "r" / "details.json").read_text())["in_flight_baseline"]
    assert (
        b["after_model"] == str(after)
        and "hexa-x-rpm-inflight.onnx" in (tmp_path / "r" / "report.md").read_text()
    )
    m0 = evaluate(
        model,
        flights_dir,
        tmp_path / "r0",
        plots=False,
        threads=1,
        in_flight_baseline=on,
        in_flight_model=None,
    )
    assert m["per_rotor_mae_pt"] != m0["per_rotor_mae_pt"]  # the other model judged
    with pytest.raises(ModelError, match="in-flight baseline only"):
        evaluate(after, flights_dir, tmp_path / "r1", plots=False, threads=1)
    with pytest.raises(ConfigError, match="needs the in-flight baseline"):
        evaluate(model, flights_dir, tmp_path / "r2", plots=False, threads=1, in_flight_model=after)


def test_record_flights_from_regenerated_data(flights_dir: Path, tmp_path: Path) -> None:
    """``record-flights`` draws the split again from the flight names: the training and
    validation flights it records are the run's own; with the model's manifest the log hashes
    too, with another one the names alone; a folder whose split misses the test flights is
    refused."""
    from dataclasses import replace

    import onnx

    from training.onnx_meta import save_onnx
    from training.protocols import record_flights

    cfg = TrainConfig(model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1)
    fit(flights_dir, tmp_path / "run", cfg, progress=False)
    path = export_run(tmp_path / "run", tmp_path / "m.onnx")
    meta = Model.load(path).meta
    blank = replace(meta, train_flights={}, val_flights={})
    save_onnx(onnx.load(str(path)), blank, path)
    out = record_flights(path, flights_dir, write=True)
    assert out["manifest_matches"] and (out["train"], out["val"], out["test"]) == (7, 2, 3)
    again = Model.load(path).meta
    assert dict(again.train_flights) == dict(meta.train_flights)
    assert dict(again.val_flights) == dict(meta.val_flights)
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in flights_dir.iterdir():
        if p.suffix in (".bin", ".json"):
            (copy / p.name).symlink_to(p)
    (copy / "manifest.json").write_text('{"regenerated": true}')
    record_flights(path, copy, write=True)
    names_only = Model.load(path).meta
    assert set(names_only.train_flights) == set(meta.train_flights)
    assert not any(names_only.train_flights.values())
    assert names_only.training["flights_record"]["hashes"] is False
    (copy / "flight000.json").unlink()
    with pytest.raises(FdiError, match="does not give"):
        record_flights(path, copy)


def test_the_model_for_after_the_baseline_is_checked_too(flights_dir: Path) -> None:
    """A flight the model for after the in-flight baseline trained on is refused, though the
    model it follows never saw it; the proof counts that model's flights."""
    from types import SimpleNamespace

    from training.dataset import list_flights
    from training.evaluate import Selection, check_after_model

    labels = list_flights(flights_dir)[:3]
    after = SimpleNamespace(
        meta=SimpleNamespace(
            name="after", train_flights={labels[1].name: "x"}, val_flights={"other": "y"}
        )
    )
    sel = Selection(labels, "flight", True, {})
    with pytest.raises(
        FdiError, match=f"not held out from after: {labels[1].name} \\(trained on\\)"
    ):
        check_after_model(SimpleNamespace(after=after, several=None, noisy=None), sel)  # type: ignore[arg-type]
    after.meta.train_flights = {"unrelated": "z"}
    check_after_model(SimpleNamespace(after=after, several=None, noisy=None), sel)  # type: ignore[arg-type]
    assert sel.proof["after_model"] == {"train_flights": 1, "val_flights": 1}
    noisy = SimpleNamespace(
        model=SimpleNamespace(meta=after.meta, path=Path("noisy.onnx")), after=None
    )
    after.meta.train_flights = {labels[2].name: "w"}
    with pytest.raises(FdiError, match=f"not held out from after: {labels[2].name}"):
        check_after_model(SimpleNamespace(after=None, several=None, noisy=noisy), sel)  # type: ignore[arg-type]


def test_fit_names_the_epoch_it_keeps(
    flights_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``fdi-train fit`` prints the epoch whose weights the run keeps (the best validation MSE),
    not only the last one."""
    from training.train import main

    out = tmp_path / "run"
    args = ["--data", str(flights_dir), "--out", str(out), "--model", "compact", "--epochs", "3"]
    assert main([*args, "--threads", "1", "--no-progress"]) == 0
    history = json.loads((out / "history.json").read_text())
    best = min(history, key=lambda e: e["val_mse"])
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert f"3 epochs, kept epoch {best['epoch']} (val MSE {best['val_mse']:.5f};" in line
