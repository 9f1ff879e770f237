"""The report's comparison with the paper: ordering verdicts from paired differences, and the ablation table."""

import hashlib
import json

import numpy as np

from semantic_exploration.evaluation.report import ablation_markdown, ordering_markdown, table1_markdown


def _entry(scores: np.ndarray, buildings: np.ndarray) -> dict:
    cell = {"mean": float(scores.mean()), "low": float(scores.min()), "high": float(scores.max())}
    return {"score_m2": cell, "coverage_pct": cell, "collisions": cell,
            "per_episode": {"building_seed": buildings.tolist(), "score_m2": scores.tolist()}}


def _payload(means: dict[str, float]) -> dict:
    rng = np.random.default_rng(0)
    buildings = np.repeat(np.arange(10), 4)
    noise = rng.normal(0.0, 1.0, len(buildings))
    table = {m: {k: _entry(mean + noise + rng.normal(0, 0.1, len(buildings)), buildings)
                 for k in ("room", "corridor")} for m, mean in means.items()}
    protocol = {"starts_per_kind": 40, "buildings": 10, "split": "test", "episode_steps": 200, "interval": "95%"}
    return {"table1": table, "protocol": protocol, "provenance": {}}


def test_orderings_hold_reverse_or_tie_by_the_paired_interval() -> None:
    payload = _payload({"random": 10.0, "rgb-lstm": 20.0, "ours": 15.0, "depth-lstm-8m": 15.02, "frontier": 12.0})
    text = ordering_markdown(payload)
    rows = {line.split("|")[1].strip(): line for line in text.splitlines()[2:] if line.startswith("|")}
    assert rows["random < rgb-lstm"].count("| yes") == 2
    assert rows["rgb-lstm < ours"].count("reversed") == 2
    assert rows["depth-lstm-8m < ours"].count("tie") == 2
    assert rows["frontier < ours (not in the paper)"].count("| yes") == 2
    assert "depth-lstm" not in " ".join(k for k in rows if "depth-lstm <" in k)  # absent methods are left out


def test_ablations_leave_table1_and_get_the_papers_ratios() -> None:
    payload = _payload({"ours": 30.0, "random": 10.0, "cnn-projection": 12.0})
    assert "cnn-projection" not in table1_markdown(payload)
    ablation = ablation_markdown(payload)
    assert "| cnn-projection |" in ablation
    assert f"({84.40 / 57.34:.2f})" in ablation and f"({102.65 / 102.80:.2f})" in ablation
    assert ablation_markdown(_payload({"ours": 1.0, "random": 1.0})) == ""


def _run(methods: dict[str, float], **protocol: object) -> dict:
    payload = _payload(methods)
    payload["protocol"].update({"batch": 25, "seed": 0, **protocol})
    payload["provenance"] = {"preset_sha256": "p", "checkpoint_weights_sha256": "w", "baseline_checkpoints": {}}
    payload["methods"] = {m: m for m in methods}
    payload["timing"] = {"cpu_ms_per_robot_step": {m: 1.0 for m in methods}, "wall_s": 1.0}
    return payload


def test_a_merged_run_is_paired_with_the_base_runs_ours_and_random() -> None:
    import pytest

    from semantic_exploration.evaluation.evaluate import merge_payloads

    base, extra = _run({"ours": 30.0, "random": 10.0}), _run({"depth-lstm": 40.0})
    merged = merge_payloads(base, extra)
    assert list(merged["table1"]) == ["ours", "random", "depth-lstm"]
    entry = merged["table1"]["depth-lstm"]["room"]
    expected = np.mean(np.subtract(entry["per_episode"]["score_m2"], base["table1"]["ours"]["room"]["per_episode"][
        "score_m2"]))
    assert entry["difference_vs_ours_m2"]["mean"] == pytest.approx(expected)
    assert entry["ratio_vs_random"]["mean"] == pytest.approx(4.0, rel=0.05)
    assert merged["provenance"]["merged_runs"][0]["methods"] == ["depth-lstm"]
    assert "depth-lstm" not in base["table1"]  # the base payload is left as it was
    with pytest.raises(ValueError, match="protocol starts_per_kind"):
        merge_payloads(base, _run({"depth-lstm": 1.0}, starts_per_kind=20))
    with pytest.raises(ValueError, match="'ours' is in both runs"):
        merge_payloads(base, _run({"ours": 1.0}))
    other_weights = _run({"depth-lstm": 1.0})
    other_weights["provenance"]["checkpoint_weights_sha256"] = "v"
    merged = merge_payloads(base, other_weights)  # depth-lstm has its own weights: ours' do not matter
    assert merged["provenance"]["merged_runs"][0]["checkpoint_weights_sha256"] == "v"
    frontier = _run({"frontier": 1.0})  # frontier maps with ours' segmenter: its weights must be the base run's
    frontier["provenance"]["checkpoint_weights_sha256"] = "v"
    with pytest.raises(ValueError, match="different weights of ours, which \\['frontier'\\] use"):
        merge_payloads(base, frontier)


def test_a_retrained_models_rows_replace_its_earlier_merged_run_whole() -> None:
    import pytest

    from semantic_exploration.evaluation.evaluate import merge_payloads

    base = merge_payloads(_run({"ours": 30.0, "random": 10.0}), _run({"depth-lstm": 40.0, "rgb-lstm": 20.0}))
    base = merge_payloads(base, _run({"depth-lstm-8m": 35.0}))
    with pytest.raises(ValueError, match="'depth-lstm' is in both runs"):
        merge_payloads(base, _run({"depth-lstm": 50.0}))
    with pytest.raises(ValueError, match="merged with \\['rgb-lstm'\\]"):
        merge_payloads(base, _run({"depth-lstm": 50.0}), replace=True)
    merged = merge_payloads(base, _run({"rgb-lstm": 25.0, "depth-lstm": 50.0}), replace=True)
    # The retrained rows take their place among the others again (the registry's order), not the end.
    runs = [run["methods"] for run in merged["provenance"]["merged_runs"]]
    assert runs == [["rgb-lstm", "depth-lstm"], ["depth-lstm-8m"]]
    assert merged["table1"]["depth-lstm"]["room"]["ratio_vs_random"]["mean"] == pytest.approx(5.0, rel=0.05)
    assert list(merged["table1"]) == ["ours", "random", "rgb-lstm", "depth-lstm", "depth-lstm-8m"]
    assert list(merged["methods"]) == list(merged["table1"])
    assert base["table1"]["depth-lstm"]["room"]["ratio_vs_random"]["mean"] == pytest.approx(4.0, rel=0.05)


def test_a_new_base_run_carries_the_earlier_merged_rows_re_paired_with_its_ours() -> None:
    import pytest

    from semantic_exploration.evaluation.evaluate import carry_over_merged_runs, merge_payloads

    earlier = merge_payloads(_run({"ours": 30.0, "random": 10.0}), _run({"depth-lstm": 40.0, "rgb-lstm": 20.0}))
    earlier = merge_payloads(earlier, _run({"depth-lstm-8m": 35.0}))
    retrained = _run({"ours": 38.0, "random": 10.0})
    retrained["provenance"]["checkpoint_weights_sha256"] = "v"  # new weights of ours
    retrained["provenance"]["training"] = {"ours": {"command": "new"}}
    for run in earlier["provenance"]["merged_runs"]:  # every run records the ours it ran beside
        run["training"] = {"ours": {"command": "old"}, **{m: {"command": m} for m in run["methods"]}}
    carried = carry_over_merged_runs(retrained, earlier)
    assert carried["provenance"]["training"]["ours"] == {"command": "new"}
    assert carried["provenance"]["training"]["rgb-lstm"] == {"command": "rgb-lstm"}
    # The same rows as merging the earlier runs into the new base run would give, paired with the new ours.
    expected = merge_payloads(merge_payloads(retrained, _run({"depth-lstm": 40.0, "rgb-lstm": 20.0})),
                              _run({"depth-lstm-8m": 35.0}))
    assert list(carried["table1"]) == list(expected["table1"])
    for method in ("depth-lstm", "rgb-lstm", "depth-lstm-8m"):
        assert carried["table1"][method] == expected["table1"][method]
    assert carried["table1"]["depth-lstm"]["room"]["difference_vs_ours_m2"]["mean"] == pytest.approx(2.0, abs=0.1)
    runs = [run["methods"] for run in carried["provenance"]["merged_runs"]]
    assert runs == [["depth-lstm", "rgb-lstm"], ["depth-lstm-8m"]]
    assert all(run["carried_over"] for run in carried["provenance"]["merged_runs"])
    with_frontier = merge_payloads(earlier, _run({"frontier": 20.0}))  # frontier maps with ours' segmenter
    with pytest.raises(ValueError, match="cannot carry over \\['frontier'\\]"):
        carry_over_merged_runs(retrained, with_frontier)


def test_runs_whose_presets_differ_only_in_training_fields_merge() -> None:
    import pytest

    from semantic_exploration.checkpoint import preset_fingerprint
    from semantic_exploration.config import LITE, with_overrides
    from semantic_exploration.evaluation.evaluate import merge_payloads, preset_eval_digest

    assert preset_eval_digest(with_overrides(LITE, {"train.gae_lambda": 1.0})) == preset_eval_digest(LITE)
    assert preset_eval_digest(with_overrides(LITE, {"camera.width": 64})) != preset_eval_digest(LITE)
    # A field added since, at the value that behaves as before it existed, keeps the digests recorded before it.
    paper_aem = with_overrides(LITE, {"map.non_floor_evidence": 0.0})
    fingerprint = {key: value for key, value in preset_fingerprint(paper_aem).items() if key != "train"}
    del fingerprint["map"]["non_floor_evidence"]
    before = hashlib.sha256(json.dumps(fingerprint, sort_keys=True, default=list).encode()).hexdigest()
    assert preset_eval_digest(paper_aem) == before
    assert preset_eval_digest(LITE) != preset_eval_digest(paper_aem)  # lite's AEM marks cells seen as not floor
    base, extra = _run({"ours": 30.0, "random": 10.0}), _run({"depth-lstm": 40.0})
    extra["provenance"]["preset_sha256"] = "q"  # e.g. a learning-rate schedule changed since
    with pytest.raises(ValueError, match="different presets"):  # without the evaluation digests: the whole preset
        merge_payloads(base, extra)
    for run in (base, extra):
        run["provenance"]["preset_eval_sha256"] = "e"
    assert "depth-lstm" in merge_payloads(base, extra)["table1"]
    extra["provenance"]["preset_eval_sha256"] = "f"  # a camera, map or network field differs
    with pytest.raises(ValueError, match="different presets"):
        merge_payloads(base, extra)


def test_runs_whose_presets_differ_only_in_agent_input_fields_pair() -> None:
    import pytest

    from semantic_exploration.config import LITE, with_overrides
    from semantic_exploration.evaluation.evaluate import merge_payloads, preset_eval_digest, preset_pairing_digest

    paper_aem = with_overrides(LITE, {"map.non_floor_evidence": 0.0})
    # Rows recorded before lite's AEM changed (eval digest only) pair with rows recorded after it.
    assert preset_pairing_digest(LITE) == preset_pairing_digest(paper_aem) == preset_eval_digest(paper_aem)
    assert preset_pairing_digest(with_overrides(LITE, {"map.free_threshold": 0.5})) != preset_pairing_digest(LITE)
    base, extra = _run({"ours": 30.0, "random": 10.0}), _run({"depth-lstm": 40.0})
    base["provenance"].update(preset_eval_sha256=preset_eval_digest(LITE),
                              preset_pairing_sha256=preset_pairing_digest(LITE))
    extra["provenance"]["preset_eval_sha256"] = preset_eval_digest(paper_aem)
    assert "depth-lstm" in merge_payloads(base, extra)["table1"]
    extra["provenance"]["preset_eval_sha256"] = preset_eval_digest(with_overrides(paper_aem, {"map.cell_m": 0.05}))
    with pytest.raises(ValueError, match="different presets"):
        merge_payloads(base, extra)
    # Rows that use ours' weights still need the same weights, and with them the same agent-input fields.
    extra = _run({"frontier": 40.0})
    extra["provenance"].update(preset_eval_sha256=preset_eval_digest(paper_aem), checkpoint_weights_sha256="v")
    with pytest.raises(ValueError, match="different weights of ours"):
        merge_payloads(base, extra)


def test_the_budget_names_an_earlier_checkpoint_chosen_on_validation() -> None:
    from semantic_exploration.evaluation.report import _budget

    run = {"run_env_steps": 1117440, "run_wall_s": 1800.0}
    assert _budget({**run, "env_steps": 1117440}) == "1117k steps, 30 min"
    assert _budget({**run, "env_steps": 256000}) == "1117k steps, 30 min (256k chosen)"
