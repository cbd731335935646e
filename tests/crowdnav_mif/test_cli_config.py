"""``crowdnav-mif config show | schema``: the resolved setup and the JSON schema."""

from __future__ import annotations

import json

import yaml

from crowdnav_mif.cli import main


def test_config_show_resolves_the_setup_with_every_env_key(capsys):
    assert main(["config", "show", "ppo_mif_wlstm", "--set", "env.density=3", "--json"]) == 0
    cfg = json.loads(capsys.readouterr().out)
    assert cfg["env"]["density"] == 3 and cfg["env"]["observation"]["predictor"] == "mif-wlstm"
    assert cfg["env"]["v_max"] == 1.2 and cfg["env"]["reactive"]["pass_angle"] == 20.0
    assert cfg["eval_env"]["split"] == "train" and cfg["eval_env"]["density"] == 3
    from crowdnav_mif.agents.config import load_agent_config

    agent = load_agent_config("ppo_mif_wlstm", assignments=["env.density=3"])
    assert cfg["ppo"] == agent["ppo"] and cfg["train"] == agent["train"]


def test_config_show_prints_yaml_by_default(capsys):
    assert main(["config", "show"]) == 0
    cfg = yaml.safe_load(capsys.readouterr().out)
    assert cfg["name"] == "ppo" and cfg["env"]["density"] == 1


def test_config_show_set_goes_through_the_schema(capsys):
    assert main(["config", "show", "ppo_cv", "--set", "env.observation.top_n=35"]) == 1
    err = capsys.readouterr().err.strip()
    assert err == ("crowdnav-mif config: error: agent config env: env config "
                   "'observation.top_n' must be an integer <= 34 (there are 34 intentions), "
                   "got 35")
    assert main(["config", "show", "ppo_cv", "--set", "ppo.n_stepz=3"]) == 1
    assert capsys.readouterr().err.startswith(
        "crowdnav-mif config: error: unknown key 'n_stepz' in agent config.ppo (known keys: ")


def test_a_yaml_file_goes_through_the_same_schema(tmp_path, capsys):
    f = tmp_path / "mine.yaml"
    f.write_text("base: ppo_cv.yaml\nenv:\n  action_type: tank\n", encoding="utf-8")
    f.with_name("ppo_cv.yaml").write_text("name: mine\n", encoding="utf-8")
    assert main(["config", "show", str(f)]) == 1
    assert capsys.readouterr().err.strip() == (
        "crowdnav-mif config: error: agent config env: env config 'action_type' must be one "
        "of ('holonomic', 'unicycle'), got 'tank'")


def test_config_schema_prints_both_json_schemas(capsys):
    assert main(["config", "schema"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"env", "agent"}
    assert doc["env"]["properties"]["density"]["default"] == 1
    assert doc["agent"]["$defs"]["PPOConfig"]["properties"]["gamma"]["maximum"] == 1.0
    assert main(["config", "schema", "--section", "env"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "EnvConfig"


def test_config_schema_writes_the_docs_table(tmp_path, capsys):
    from crowdnav_mif.envs.schema import DOC_BEGIN, DOC_END

    doc = tmp_path / "env.md"
    doc.write_text(f"# env\n\n{DOC_BEGIN}\nstale\n{DOC_END}\n\nafter\n", encoding="utf-8")
    assert main(["config", "schema", "--write-docs", str(doc)]) == 0
    text = doc.read_text(encoding="utf-8")
    assert "stale" not in text and text.endswith(f"{DOC_END}\n\nafter\n")
    assert "| `observation.top_n` | `3` | ≥ 1, ≤ 34 |" in text
    assert main(["config", "schema", "--markdown"]) == 0
    assert capsys.readouterr().out in text
