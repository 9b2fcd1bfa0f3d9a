"""The benchmark code's structure and exactness (never its timings): rows and columns, FLOP counts, the report file."""
import pytest
import torch
from torch import nn

from zoo.bench import efficiency, main
from zoo.bench.report import HEADER, write_section
from zoo.metrics.efficiency import flop_counter


def test_tiny_efficiency_bench_has_every_row_and_column(tiny):
    from components.losses import LossConfig, lam_loss
    from zoo.config import build_lam

    rows = efficiency.measure("tiny", rounds=2, warmup=0)
    assert [r.preset for r in rows] == list(efficiency.ROWS)
    for r in rows:
        assert len(r.step_s) == 2 and r.frames == 16 and r.frames_per_s > 0 and r.peak_mb > 0 and r.gflops_lam > 0
    # the bench's count is the LAM's forward + loss + backward on the encoder's features, per frame
    cfg = tiny("preset=act_lam", "dims.frames=16")
    torch.manual_seed(0)
    lam = build_lam(cfg)
    f = torch.randn(1, 16, cfg.dims.grid**2, cfg.dims.feat)
    with flop_counter() as count:
        lam_loss(lam(f), LossConfig())[0].backward()
    act = rows[-1]
    assert act.preset == "act_lam" and act.gflops_lam == pytest.approx(count.get_total_flops() / 16 / 1e9)
    assert act.params == sum(lam.part_params(trainable_only=True).values())
    table = efficiency.table(rows).splitlines()
    assert len(table) == 2 + len(rows) and all(line.count("|") == 16 for line in table)
    assert table[-1].startswith("| act_lam |") and " 1.00 | 1.00 |" in table[-1]  # act_lam's ratios to itself
    assert len(efficiency.targets(rows, "paper")) == 3 and len(efficiency.targets(rows, "tiny")) == 2


def test_bench_flop_counts_are_exact_for_linear_and_attention():
    layer, x = nn.Linear(24, 10), torch.randn(8, 24, requires_grad=True)
    with flop_counter() as count:
        layer(x).sum().backward()
    assert count.get_total_flops() == 3 * 2 * 8 * 24 * 10  # forward, grad input, grad weight
    q, k, v = (torch.randn(1, 2, 6, 8, requires_grad=True) for _ in range(3))
    with flop_counter() as count:
        nn.functional.scaled_dot_product_attention(q, k, v)
    assert count.get_total_flops() == 2 * 2 * 6 * 6 * (8 + 8)  # QK^T and AV


def test_dinov2_base_count_matches_the_vit_b_formula():
    pytest.importorskip("transformers")
    n, d, layers = 257, 768, 12  # 16x16 patches + CLS at 224x224, ViT-B
    per_layer = 2 * n * d * d * (3 + 1 + 8) + 2 * 2 * n * n * d  # qkv, out, MLP x4; QK^T and AV
    patch_embed = 2 * 256 * d * 3 * 14 * 14
    assert efficiency.dinov2_base_gflops() == pytest.approx((layers * per_layer + patch_embed) / 1e9, rel=1e-9)


def test_write_section_replaces_only_its_own_section(tmp_path):
    path = tmp_path / "BENCHMARKS.md"
    write_section(path, "A", "first")
    write_section(path, "B", "| x |\n|---|")
    write_section(path, "A", "second")
    text = path.read_text()
    assert text.startswith(HEADER.strip().splitlines()[0])
    assert text.count("## A") == 1 and "second" in text and "first" not in text
    assert text.index("## A") < text.index("## B") and "| x |" in text


def test_cache_bench_reads_the_same_values_three_ways():
    from zoo.bench.sweep import cache_epochs

    out = cache_epochs(repeats=1, scale="tiny")
    assert set(out) == {"cached", "cached, numpy read (before)", "re-encoding", "frames"}
    assert all(v > 0 for v in out.values())


def test_bad_bench_arguments_are_one_line_errors(capsys):
    assert main(["efficiency", "--rounds", "0", "--no-write"]) == 2
    assert "--rounds must be >= 1" in capsys.readouterr().err
    assert main(["efficiency", "--scale", "tiny", "--presets", "act_lamm", "--no-write"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "act_lamm" in err and "act_lam" in err


def test_sweep_report_has_every_row_and_target():
    from zoo.bench.sweep import report

    result = {"steps": 10, "repeats": 1, "overhead_steps": 5, "direct": [2.0] * 4, "short": (14.0, [2.5] * 4, 4.0),
              "slots": {1: (44.0, [10.5] * 4, 2.0), 2: (25.0, [10.5] * 4, 2.0)},
              "cache": {"cached": 0.1, "cached, numpy read (before)": 0.3, "re-encoding": 1.0, "frames": 1000.0}}
    text = report(result)
    assert "| 1 | 44.0 | 10.5 | 0.95 |" in text and "| 2 | 25.0 | 10.5 | 0.84 |" in text
    assert "of which 4.0 s come before" in text and "= 0.5 s per trial, 0.8% of a 60-second trial" in text
    assert "spread over the 4 trials 2.5%" in text
    assert "scaling 1 -> 2 concurrent trials: 1.76x" in text and "cached vs re-encoding = 10.0x" in text


def test_tiny_flops_bench_has_both_steps_and_op_shares():
    from zoo.bench import flops

    m = flops.measure("tiny", rounds=1, top=4)
    pretrain, trial = m["steps"]["pretrain"], m["steps"]["fdm trial"]
    assert m["peak"] > 0 and pretrain["seconds"] > 0 and trial["seconds"] > 0
    # the FDM trial trains the FDM alone, on L_grid: no decoder, no extra IDM passes, no gradients into frozen parts
    assert 0 < trial["flops"] < pretrain["flops"]
    for step in (pretrain, trial):
        assert len(step["ops"]) == 4 and all(0 <= t <= 1 and 0 <= f <= 1 for _, t, f in step["ops"])
    text = flops.report(m)
    assert "of the matmul limit" in text and text.count("| pretrain |") == 1 and text.count("| fdm trial |") == 1


def test_file_seconds_sums_each_files_durations_and_the_suite_orders_files_by_them():
    import importlib.util
    from pathlib import Path

    import conftest

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "file_seconds.py"
    spec = importlib.util.spec_from_file_location("file_seconds", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    log = ("============ slowest durations ============\n"
           "40.50s call     tests/test_a.py::test_one[x]\n2.00s setup    tests/test_a.py::test_one[x]\n"
           "90.00s call     tests/test_b.py::test_two\n1.00s call     tests/test_c.py::test_three\n"
           "648 passed in 100.00s\n")
    assert module.file_seconds(log) == {"test_b.py": 90, "test_a.py": 42}  # heaviest first; under 5 s: light
    shipped = conftest.FILE_SECONDS
    assert shipped and list(shipped.values()) == sorted(shipped.values(), reverse=True)
    assert all((Path(__file__).parent / name).is_file() for name in shipped), "a listed test file is gone"
