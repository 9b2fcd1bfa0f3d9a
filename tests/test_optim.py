"""zoo.optim's AdamW and SGD are torch's updates bit for bit, read and write torch's state layout, and import no
torch._dynamo (what they exist to avoid)."""
import subprocess
import sys

import pytest
import torch

from zoo import optim


def _model(seed: int) -> torch.nn.Module:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(6, 8), torch.nn.GELU(), torch.nn.Linear(8, 3))


def _train(model, opt, steps, seed=1):
    gen = torch.Generator().manual_seed(seed)
    for step in range(steps):
        x = torch.randn(16, 6, generator=gen)
        opt.zero_grad()
        model[0].weight.requires_grad_(step % 3 != 1)  # a parameter without a gradient on some steps
        model(x).square().mean().backward()
        opt.param_groups[0]["lr"] *= 0.9  # a schedule writes the group's lr, as training does
        opt.step()
        model[0].weight.requires_grad_(True)


KINDS = {
    "adamw": (lambda p: torch.optim.AdamW(p, lr=3e-3, betas=(0.8, 0.95), eps=1e-6, weight_decay=0.1),
              lambda p: optim.AdamW(p, lr=3e-3, betas=(0.8, 0.95), eps=1e-6, weight_decay=0.1)),
    "sgd": (lambda p: torch.optim.SGD(p, lr=0.05), lambda p: optim.SGD(p, lr=0.05)),
}


@pytest.mark.parametrize("kind", KINDS)
def test_the_same_weights_as_torch_and_adamw_resumes_across_the_two(kind):
    theirs, ours = _model(0), _model(0)
    make_theirs, make_ours = KINDS[kind]
    opt_theirs, opt_ours = make_theirs(theirs.parameters()), make_ours(ours.parameters())
    _train(theirs, opt_theirs, 7)
    _train(ours, opt_ours, 7)
    for a, b in zip(theirs.parameters(), ours.parameters()):
        assert torch.equal(a, b)

    if kind != "adamw":  # only training's AdamW is checkpointed
        return
    # a torch state into ours (an older checkpoint) and ours into torch: the next steps stay equal
    saved_theirs, saved_ours = opt_theirs.state_dict(), opt_ours.state_dict()
    assert saved_ours["param_groups"][0]["params"] == saved_theirs["param_groups"][0]["params"]
    assert {i: set(s) for i, s in saved_ours["state"].items()} == {i: set(s) for i, s in saved_theirs["state"].items()}
    ours_again, theirs_again = make_ours(ours.parameters()), make_theirs(theirs.parameters())
    ours_again.load_state_dict(saved_theirs)
    theirs_again.load_state_dict(saved_ours)
    _train(ours, ours_again, 4, seed=2)
    _train(theirs, theirs_again, 4, seed=2)
    for a, b in zip(theirs.parameters(), ours.parameters()):
        assert torch.equal(a, b)


def test_a_state_for_another_model_is_refused():
    opt = optim.AdamW(_model(0).parameters())
    with pytest.raises(ValueError, match="saved optimizer has 1 parameters, this model trains 4"):
        opt.load_state_dict(optim.AdamW([torch.zeros(2, requires_grad=True)]).state_dict())


def test_training_with_them_imports_no_dynamo():
    code = ("import sys, torch\nfrom zoo.optim import AdamW, SGD\n"
            "for make in (lambda p: AdamW(p, lr=1e-3), lambda p: SGD(p, lr=0.1)):\n"
            "    w = torch.zeros(3, requires_grad=True); opt = make([w])\n"
            "    w.sum().backward(); opt.step(); opt.zero_grad(); opt.load_state_dict(opt.state_dict())\n"
            "print('torch._dynamo' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
