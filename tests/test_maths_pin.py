"""The maths-kernel pins (cfrl.maths_pin): set before numpy and torch load, never over a user's
setting, and on an AVX2 machine the same bits as unpinned for a sample of kernels (not for
every shape: MKL_CBWR moves cfrl tune's result on this host, docs/reproducibility.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from cfrl import maths_pin

# a small training step and the transcendental functions the simulation uses, hashed
_WORK = """
import hashlib, json, sys
{first}
import numpy as np, torch
torch.manual_seed(0)
torch.set_num_threads(1)
net = torch.nn.Sequential(torch.nn.Linear(57, 64), torch.nn.ReLU(), torch.nn.Linear(64, 4), torch.nn.Tanh())
opt = torch.optim.Adam(net.parameters(), lr=1e-3)
x = torch.randn(1024, 57)
for _ in range(3):
    loss = (net(x) - 0.1).pow(2).mean()
    opt.zero_grad(); loss.backward(); opt.step()
a = np.random.default_rng(0).normal(size=100_000)
parts = [p.detach().numpy().tobytes() for p in net.parameters()]
parts += [np.exp(a).tobytes(), np.sin(a).tobytes(), np.tanh(a.astype(np.float32)).tobytes(),
          (a.reshape(-1, 100) @ a.reshape(100, -1)).tobytes()]
out = {{"sha": hashlib.sha256(b"".join(parts)).hexdigest(),
       "torch": str(torch.backends.cpu.get_cpu_capability())}}
{after}
print(json.dumps(out))
"""


def _run(first: str, after: str = "", env: dict[str, str] | None = None) -> dict[str, object]:
    clean = {k: v for k, v in (env or os.environ).items() if k not in maths_pin.PINS}
    proc = subprocess.run([sys.executable, "-c", _WORK.format(first=first, after=after)], env=clean,
                          capture_output=True, text=True, timeout=120, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_pin_sets_only_what_is_unset_and_keeps_a_users_value(monkeypatch) -> None:
    monkeypatch.setattr(maths_pin, "cpu_has_avx2_fma", lambda: True)
    env = {"MKL_CBWR": "", "ATEN_CPU_CAPABILITY": "avx512"}
    done = maths_pin.pin(env)
    assert env["MKL_CBWR"] == "" and env["ATEN_CPU_CAPABILITY"] == "avx512"
    assert done == {"ONEDNN_MAX_CPU_ISA": "AVX2", "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
    assert maths_pin.pin(env) == {}


def test_a_cpu_without_avx2_gets_no_pin(monkeypatch) -> None:
    monkeypatch.setattr(maths_pin, "cpu_has_avx2_fma", lambda: False)
    env: dict[str, str] = {}
    assert maths_pin.pin(env) == {} and env == {}


def test_the_off_switch_sets_no_pin(monkeypatch) -> None:
    monkeypatch.setattr(maths_pin, "cpu_has_avx2_fma", lambda: True)
    env = {"CFRL_MATHS_PIN": "0"}
    assert maths_pin.pin(env) == {} and env == {"CFRL_MATHS_PIN": "0"}


def test_as_made_gives_the_recorded_dispatch_and_none_for_a_manifest_without_one() -> None:
    here = {"PATH": "/bin", "MKL_CBWR": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}
    recorded = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": None, "torch_cpu_capability": "AVX2"}
    assert maths_pin.as_made(recorded, here) == {"PATH": "/bin", "ATEN_CPU_CAPABILITY": "avx2",
                                                 "CFRL_MATHS_PIN": "0"}
    assert maths_pin.as_made(None, here) == {"PATH": "/bin", "CFRL_MATHS_PIN": "0"}
    assert here["MKL_CBWR"] == "AVX2"  # the caller's environment is not touched


def test_a_fresh_process_in_the_as_made_environment_dispatches_as_recorded() -> None:
    if not maths_pin.cpu_has_avx2_fma():
        return  # no pin on such a CPU either way (test_a_cpu_without_avx2_gets_no_pin)
    probe = "import cfrl\nfrom cfrl import maths_pin\nimport json\nprint(json.dumps(maths_pin.effective()))"
    for recorded, mkl in ((None, None), ({k: v for k, v in maths_pin.PINS.items()}, "AVX2")):
        env = maths_pin.as_made(recorded, dict(os.environ, **maths_pin.PINS))
        proc = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                              timeout=120, check=True)
        assert json.loads(proc.stdout.strip().splitlines()[-1])["MKL_CBWR"] == mkl


def test_importing_cfrl_first_caps_the_dispatch_at_avx2() -> None:
    if not maths_pin.cpu_has_avx2_fma():
        return  # nothing is pinned on such a CPU (the test above holds that)
    got = _run("import cfrl", "from cfrl import maths_pin; out['eff'] = maths_pin.effective()")
    assert got["torch"] == "AVX2"
    assert got["eff"]["numpy_avx512"] is False
    assert got["eff"]["MKL_CBWR"] == "AVX2" and got["eff"]["torch_cpu_capability"] == "AVX2"


def test_on_an_avx2_machine_a_sample_of_kernels_gives_the_unpinned_bits() -> None:
    unpinned = _run("")  # numpy and torch load first: no pin reaches them
    pinned = _run("import cfrl")
    if unpinned["torch"] == "AVX2":
        # the machine's own kernels are the pinned ones: nothing a version made here computed moves
        assert pinned["sha"] == unpinned["sha"]
    else:
        # an AVX-512 machine: unpinned it runs its own kernels, pinned the AVX2 ones
        assert pinned["torch"] == "AVX2" and unpinned["torch"] != "AVX2"
