"""scripts/eval_policy.py's kept episodes: one flown under other code is flown again, not reused."""

import importlib.util
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "eval_policy.py"


def _eval_policy():
    spec = importlib.util.spec_from_file_location("eval_policy", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_an_episode_kept_under_other_code_is_not_reused(monkeypatch, tmp_path):
    eval_policy = _eval_policy()
    trim = [0.0, 0.07, -0.75, 0.0]
    kept = eval_policy.fingerprint("zero", tmp_path, {}, trim)
    assert kept == eval_policy.fingerprint("zero", tmp_path, {}, trim)  # the same code: reused
    assert len(eval_policy.code_digest()) == 64
    monkeypatch.setattr(eval_policy, "code_digest", lambda: "0" * 64)  # the shield changed, say
    assert eval_policy.fingerprint("zero", tmp_path, {}, trim) != kept
