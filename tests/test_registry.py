import dataclasses
import json

import pytest
from torch import nn

from registry import IDMS, ConfigError, Registry, list_components
from zoo.config import load_config
from zoo.listing import listing


@dataclasses.dataclass
class _Cfg:
    width: int = 3


def test_duplicate_name_raises():
    reg = Registry("thing")
    reg.register("a", config=_Cfg)(nn.Identity)
    with pytest.raises(KeyError, match="already registered"):
        reg.register("a", config=_Cfg)(nn.Linear)


def test_unknown_component_lists_available_and_closest():
    with pytest.raises(ConfigError) as err:
        load_config(["scale=tiny", "idm=aq_idm"])
    assert str(err.value).startswith("unknown idm 'aq_idm': did you mean 'aq'? available: aq, deepconv, mformer, mlp; "
                                     "your own: ZOO_PLUGINS=")


def test_unknown_name_in_registry_get():
    with pytest.raises(ConfigError, match="did you mean 'deepconv'"):
        IDMS.get("deepcnv")


def test_unknown_component_key_names_its_path():
    with pytest.raises(ConfigError, match=r"^idm\.hiden: Key 'hiden' not in"):
        load_config(["scale=tiny", "idm.hiden=3"])


def test_wrong_type_names_its_path():
    with pytest.raises(ConfigError, match=r"^fdm\.depth: Value 'deep'"):
        load_config(["scale=tiny", "fdm.depth=deep"])


def test_unknown_top_level_key_is_one_line():
    with pytest.raises(ConfigError) as err:
        load_config(["scale=tiny", "loss.lambda_x=1"])
    assert "loss.lambda_x" in str(err.value) and "\n" not in str(err.value)


def test_negative_loss_weight_rejected():
    with pytest.raises(ConfigError, match="loss.lambda_v=-1.0 is negative"):
        load_config(["scale=tiny", "loss.lambda_v=-1"])


def test_override_reaches_component_config(tiny):
    assert tiny("fdm.depth=3").parts["fdm"].config.depth == 3  # explicit key beats the scale's size


def test_wildcard_listing():
    fdms = list_components("a*", "fdm")["fdm"]
    assert set(fdms) == {"add", "adaln", "at"}
    assert all(doc for doc in fdms.values())


def test_list_json_shape():
    data = json.loads(json.dumps(listing(scale="tiny")))
    assert set(data["components"]) >= {"encoder", "processor", "adapter", "idm", "fdm", "decoder"}
    assert data["components"]["idm"]["aq"]["doc"]
    act = data["presets"]["act_lam"]
    assert act["params"] == sum(act["parts"].values()) > 0
    assert set(act["parts"]) == {"processor", "adapter", "idm", "fdm", "decoder"}


def _imports(path):
    import ast

    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_training_and_planning_do_not_import_each_other():
    from pathlib import Path

    zoo_dir = Path(__file__).resolve().parent.parent / "zoo"
    assert not any(m.startswith("zoo.planning") for m in _imports(zoo_dir / "train.py"))
    for path in (zoo_dir / "planning").glob("*.py"):
        assert "zoo.train" not in _imports(path), path.name
