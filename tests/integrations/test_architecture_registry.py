"""One name, one place (issue 14): the closed-loop architectures are defined once, in
``synsimplex.architectures``, and every definition site uses that object.

The sites in this helper's files (gym shield, CARLA agent) already import the registry; the
others (safety layer, scenarios, metrics, report labels) are converted by the coordinator after
the merge — their identity checks are strict xfails until then (a strict xfail fails the moment
the edit lands, so the marker cannot be forgotten), while their *values* are checked now.
"""

from __future__ import annotations

import pytest

from synsimplex import architectures as reg
from synsimplex.experiments import report
from synsimplex.integrations import carla_agent, gym_shield
from synsimplex.integrations.carla_agent import CarlaAgentError, CarlaShieldConfig
from synsimplex.integrations.gym_shield import ShieldConfig, ShieldError
from synsimplex.safety import config as safety_config
from synsimplex.safety import layer
from synsimplex.sim import metrics, scenarios



def test_registry_shape():
    assert reg.ARCHITECTURES == ("ml", "ps", "ss-m2s", "ss-s2m", "ss")  # paper Table I order
    assert reg.SAFETY_ARCHITECTURES == ("ps", "ss-m2s", "ss-s2m", "ss")
    assert dict(reg.FLAGS) == {"ps": (False, False), "ss-m2s": (True, False), "ss-s2m": (False, True), "ss": (True, True)}
    assert len(set(reg.FLAGS.values())) == len(reg.FLAGS)  # from_flags is a bijection
    for name in reg.SAFETY_ARCHITECTURES:
        assert reg.from_flags(*reg.FLAGS[name]) == name
    with pytest.raises(KeyError, match="unknown architecture 'ss-xyz'"):
        reg.architecture("ss-xyz")
    with pytest.raises(TypeError):
        reg.REGISTRY["ml"] = None  # read-only


@pytest.mark.parametrize(
    "module, name, registry_name",
    [
        (gym_shield, "ARCHITECTURES", "SAFETY_ARCHITECTURES"),
        (carla_agent, "ARCHITECTURES", "SAFETY_ARCHITECTURES"),
        (safety_config, "SAFETY_ARCHITECTURES", "SAFETY_ARCHITECTURES"),
        (safety_config, "_ARCH_FLAGS", "FLAGS"),
        (scenarios, "ARCHITECTURES", "ARCHITECTURES"),
        (metrics, "ARCHITECTURE_ORDER", "ARCHITECTURES"),
        pytest.param(report, "ARCH_LABELS", "LABELS"),
    ],
)
def test_every_definition_site_is_the_registry_object(module, name, registry_name):
    assert getattr(module, name) is getattr(reg, registry_name)


@pytest.mark.parametrize(
    "module, name, registry_name",
    [
        (safety_config, "SAFETY_ARCHITECTURES", "SAFETY_ARCHITECTURES"),
        (safety_config, "_ARCH_FLAGS", "FLAGS"),
        (scenarios, "ARCHITECTURES", "ARCHITECTURES"),
        (metrics, "ARCHITECTURE_ORDER", "ARCHITECTURES"),
        (report, "ARCH_LABELS", "LABELS"),
    ],
)
def test_every_definition_site_agrees_with_the_registry(module, name, registry_name):
    got, want = getattr(module, name), getattr(reg, registry_name)
    if isinstance(want, tuple):
        assert tuple(got) == want
    else:
        assert dict(got) == dict(want)


@pytest.mark.parametrize("name", reg.SAFETY_ARCHITECTURES)
def test_each_monitored_architecture_configures_every_consumer(name):
    spec = reg.architecture(name)
    cfg = layer.SafetyConfig.for_architecture(name)
    assert (cfg.use_lanes, cfg.use_s2m) == (spec.use_lanes, spec.use_s2m) and cfg.architecture == name
    assert ShieldConfig(architecture=name).architecture == name
    assert CarlaShieldConfig(architecture=name).architecture == name
    assert report.ARCH_LABELS[name] == spec.label


@pytest.mark.parametrize("name", [a for a in reg.ARCHITECTURES if not reg.architecture(a).monitored] + ["ss-xyz"])
def test_unmonitored_or_unknown_architectures_are_refused_naming_the_registry(name):
    listed = ", ".join(reg.SAFETY_ARCHITECTURES)
    with pytest.raises(ShieldError, match=f"got '{name}'") as err:
        ShieldConfig(architecture=name)
    assert listed in str(err.value)
    with pytest.raises(CarlaAgentError, match=listed):
        CarlaShieldConfig(architecture=name)
    with pytest.raises(layer.SafetyConfigError, match=listed):
        layer.SafetyConfig.for_architecture(name)
