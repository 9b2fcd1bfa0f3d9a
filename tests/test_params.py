"""Trainable parameter counts at the paper scale against the paper (App. C Tab. 15, Tab. 3), within 10%."""
import pytest

from components.fdm.backbone import FDMBackbone
from registry import FDMS
from zoo.listing import preset_params

PAPER_TOTALS = {  # millions
    "act_lam": 54.6,
    "plain_lam": 118.4,
    "plain_lam_no_stt": 67.3,
    "mformer": 39.9,
    "baseline_aq": 44.7,  # Tab. 15's AQ-IDM only
    "baseline_at": 78.7,  # Tab. 15's AT-FDM only
}


def _close(ours: int, paper_m: float, tol: float = 0.10) -> bool:
    return abs(ours / 1e6 - paper_m) <= tol * paper_m


@pytest.mark.parametrize("preset", PAPER_TOTALS)
def test_preset_total_matches_paper(preset):
    ours = preset_params(preset, "paper")["params"]
    assert _close(ours, PAPER_TOTALS[preset]), f"{preset}: {ours / 1e6:.1f}M vs paper {PAPER_TOTALS[preset]}M"


def test_act_lam_parts_match_paper():
    parts = preset_params("act_lam", "paper")["parts"]
    assert parts["processor"] == 0
    assert _close(parts["idm"], 12) and _close(parts["fdm"], 18) and _close(parts["decoder"], 23)
    assert _close(parts["adapter"], 1.0, tol=0.25)  # "about 1M": 3 residual blocks at width 384 give 1.2M


def test_deepconv_and_stt_match_paper():
    parts = preset_params("plain_lam", "paper")["parts"]
    assert _close(parts["idm"], 36) and _close(parts["processor"], 51)


@pytest.mark.parametrize("fdm", [n for n in FDMS.names() if issubclass(FDMS.get(n).cls, FDMBackbone)])
def test_every_fdm_variant_on_the_shared_backbone_is_18m(fdm):
    import torch

    from zoo.config import build_lam, load_config

    cfg = load_config(["scale=paper", f"fdm={fdm}"])
    with torch.device("meta"):
        n = sum(p.numel() for p in build_lam(cfg).fdm.parameters())
    assert _close(n, 18), f"{fdm}: {n / 1e6:.1f}M"


def test_no_two_presets_compose_to_the_same_config():
    """Each preset is a different paper row, so it must be a different model or recipe (docs/design.md section 2)."""
    import json

    from omegaconf import OmegaConf

    from zoo.config import load_config, preset_names

    seen = {}
    for preset in preset_names():
        config = OmegaConf.to_container(load_config([f"preset={preset}", "scale=paper"]).yaml)
        config.pop("preset")
        key = json.dumps(config, sort_keys=True)
        assert key not in seen, f"presets {seen.get(key)} and {preset} compose to the same config"
        seen[key] = preset
