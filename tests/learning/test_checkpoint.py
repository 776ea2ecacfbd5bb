"""Checkpoints: a round trip restores a run exactly; damaged or foreign files are refused by name."""

import random

import numpy as np
import pytest
import torch

from stlkit.errors import DataError
from stlkit.learning import checkpoint as ckpt
from stlkit.learning.checkpoint import load_checkpoint, load_critic, restore, rng_state, save_checkpoint, set_rng_state
from stlkit.learning.critic import Critic
from stlkit.learning.td import make_optimizer


def trained() -> tuple[Critic, torch.optim.Optimizer]:
    torch.manual_seed(0)
    critic = Critic()
    opt = make_optimizer(critic)
    for _ in range(2):  # so that Adam has moments to save
        opt.zero_grad()
        sum(p.square().sum() for p in critic.parameters()).backward()
        opt.step()
    return critic, opt


@pytest.fixture
def saved(tmp_path):
    critic, opt = trained()
    path = save_checkpoint(tmp_path / "last.pt", critic, opt, step=1234, config={"rule": "R_G1", "lam": 0.95})
    return path, critic, opt


def test_round_trip_restores_model_optimizer_step_and_config(saved):
    path, critic, opt = saved
    fresh = Critic()
    fresh_opt = make_optimizer(fresh)
    ck = restore(path, fresh, fresh_opt)
    assert ck["step"] == 1234 and ck["config"] == {"rule": "R_G1", "lam": 0.95}
    for a, b in zip(critic.state_dict().values(), fresh.state_dict().values()):
        assert torch.equal(a, b)
    assert repr(fresh_opt.state_dict()) == repr(opt.state_dict())
    assert torch.equal(load_critic(path).value[0].weight, critic.value[0].weight)


def test_random_generators_resume_where_they_were(tmp_path):
    gen = np.random.default_rng(7)
    gen.random()
    random.seed(1), np.random.seed(2), torch.manual_seed(3)
    path = save_checkpoint(tmp_path / "c.pt", Critic(), rng=rng_state(gen))
    want = (random.random(), np.random.random(), torch.rand(1).item(), gen.random())
    random.seed(9), np.random.seed(9), torch.manual_seed(9)
    gen2 = np.random.default_rng(0)
    set_rng_state(load_checkpoint(path)["rng"], gen2)
    assert (random.random(), np.random.random(), torch.rand(1).item(), gen2.random()) == want


def test_saving_is_atomic(tmp_path, saved, monkeypatch):
    path, critic, _ = saved
    assert sorted(p.name for p in path.parent.iterdir()) == ["last.pt"]  # no temporary left behind

    def crash(obj, f, *a, **k):
        f.write(b"half a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", crash)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, Critic(width=16), step=99)
    monkeypatch.undo()
    assert load_checkpoint(path)["step"] == 1234  # the old checkpoint survives the crash intact
    assert sorted(p.name for p in path.parent.iterdir()) == ["last.pt"]


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "flipped byte"])
def test_damaged_files_are_refused(saved, damage):
    path, _, _ = saved
    data = bytearray(path.read_bytes())
    if damage == "truncated":
        data = data[: len(data) // 2]
    elif damage == "garbage":
        data = bytearray(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    elif damage == "empty":
        data = bytearray()
    else:  # one byte in the middle of the weights: torch itself does not notice
        data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DataError, match="last.pt") as err:
        load_checkpoint(path)
    assert "corrupt" in str(err.value)


def test_a_missing_file_is_refused(tmp_path):
    with pytest.raises(DataError, match="nope.pt.*no such checkpoint"):
        load_checkpoint(tmp_path / "nope.pt")


def rewrite(path, **changes):
    """The checkpoint at path with some entries changed (None removes one), digest renewed."""
    ck = torch.load(path, weights_only=True)
    for k, v in changes.items():
        if v is None:
            del ck[k]
        else:
            ck[k] = v
    ck["digest"] = ckpt._digest({k: v for k, v in ck.items() if k != "digest"})
    torch.save(ck, path)


def test_foreign_files_are_refused(saved):
    path, _, _ = saved
    torch.save({"state_dict": Critic().state_dict()}, path)  # someone else's checkpoint
    with pytest.raises(DataError, match="last.pt: not an stlkit critic checkpoint"):
        load_checkpoint(path)


def test_a_pickled_object_is_refused_without_running_it(tmp_path):
    path = tmp_path / "evil.pt"
    torch.save({"kind": ckpt.KIND, "payload": DataError("x")}, path)  # not a plain tensor/container
    with pytest.raises(DataError, match="evil.pt: not a readable checkpoint"):
        load_checkpoint(path)


@pytest.mark.parametrize("changes, message", [
    ({"format": 0}, "format version 0, this stlkit reads version 2"),
    ({"optimizer": None}, "lacks optimizer"),
    ({"features": {"node": ["PosEgoFrameX"], "edge": [], "ego": []}}, "made for the features"),
])
def test_other_formats_and_layouts_are_refused(saved, changes, message):
    path, _, _ = saved
    rewrite(path, **changes)
    with pytest.raises(DataError, match=message):
        load_checkpoint(path)


def test_another_architecture_is_refused(tmp_path):
    path = save_checkpoint(tmp_path / "narrow.pt", Critic(width=16), step=1)
    with pytest.raises(DataError, match="narrow.pt: checkpoint is for another critic architecture.*width"):
        restore(path, Critic())
    assert load_critic(path).config["width"] == 16  # it is a fine checkpoint of its own critic


def test_weights_that_do_not_fit_are_refused(saved):
    path, _, _ = saved
    ck = torch.load(path, weights_only=True)
    model = dict(ck["model"])
    model["value.0.weight"] = torch.zeros(3, 3)
    rewrite(path, model=model)
    with pytest.raises(DataError, match="weights do not fit its critic configuration .first difference: "
                                        "value.0.weight"):
        restore(path, Critic())


def _rng(**parts):
    state = rng_state(np.random.default_rng(0))
    state.update(parts)
    return state


@pytest.mark.parametrize("changes, message", [
    ({"step": "12"}, "step '12' is not a whole number of steps >= 0"),
    ({"step": -5}, "step -5 is not a whole number"),
    ({"step": True}, "step True is not a whole number"),
    ({"config": [1, 2]}, "run configuration is a list, expected a mapping"),
    ({"optimizer": "adam"}, "optimizer state is a str, expected a mapping"),
    ({"critic": {**Critic().config, "width": 3_000_000}}, "critic width 3000000 or layers 3 lie outside 1..1024"),
    ({"critic": {**Critic().config, "layers": 0}}, "lie outside"),
    ({"critic": {**Critic().config, "head": [10**9]}}, "critic head .1000000000. is not at most 8 layer sizes"),
    ({"critic": {**Critic().config, "node_dim": 99}}, "critic node_dim is 99, the features have"),
    ({"critic": {**Critic().config, "value_scale": float("nan")}}, "value_scale nan is not a positive number"),
    ({"critic": {**Critic().config, "colour": "red"}}, "unknown critic configuration"),
    ({"critic": {**Critic().config, "width": 16}}, "weights do not fit its critic configuration"),
    ({"rng": _rng(python=(3, (1, 2), None))}, "unusable random state"),
    ({"rng": _rng(numpy=["MT19937", torch.zeros(3, dtype=torch.int64), 0, 0, 0.0])}, "unusable random state"),
    ({"rng": _rng(torch=torch.zeros(7, dtype=torch.uint8))}, "unusable random state"),
    ({"rng": _rng(generator={"bit_generator": "Nope"})}, "unusable random state"),
    ({"rng": "seed 0"}, "unusable random state"),
])
def test_crafted_content_with_a_renewed_digest_is_refused(saved, changes, message):
    """A digest proves only that the content is whole; what it asks for must still be sound, and
    nothing it asks for is allocated before that is checked."""
    path, _, _ = saved
    rewrite(path, **changes)
    with pytest.raises(DataError, match="last.pt: checkpoint .*" + message):
        load_checkpoint(path)
