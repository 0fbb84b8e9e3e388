"""The environment pages of the docs, generated at build time from the code, its docstrings and the presets.

One page per registered id (``environments/<Name>-v<N>.md``) and one per
preset an id can load (``environments/presets/<preset>.md``), in
Gymnasium's sections (Description, Action Space, Observation Space,
Rewards, Starting State, Episode End, Arguments, Version History). The id
pages take the sections' text from :class:`cranegym.CraneEnv`'s docstring;
every page adds the tables of its preset from the code: the action and
observation spaces of the env it builds (the entries' names from the Rust
core), and every parameter of the resolved config with its value, its
documentation from the Rust config structs (``env/src``) and the preset
file's comment. Sphinx connects :func:`generate` to ``builder-inited``;
``python docs/_ext/cranegym_pages.py`` writes the pages alone.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import tomlkit

import cranegym
from cranegym import _native

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
OUT = DOCS / "environments"
SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End", "Arguments", "Version History")
# The config sections of each Gymnasium section on a preset page.
PRESET_SECTIONS = {
    "Rewards": ["task.reward"],
    "Starting State": ["task.start", "task.target", "randomize"],
    "Episode End": ["task"],
}
DISTRIBUTIONS = {"uniform", "loguniform", "choice"}
# The Rust structs behind the config's sections (env/src/config/schema.rs, env/src/model/params.rs).
ROOT_STRUCT = "EnvConfig"


def ids() -> list[str]:
    return sorted(env_id for env_id in gym.registry if env_id.startswith("cranegym/"))


def page_name(env_id: str) -> str:
    return env_id.removeprefix("cranegym/")


def docstring_sections(doc: str) -> tuple[str, dict[str, str]]:
    """The summary and the ``## `` sections of a Gymnasium-style docstring, as MyST Markdown."""
    lines = [line[4:] if line.startswith("    ") else line for line in doc.splitlines()]
    text = myst("\n".join(lines))
    summary, *parts = re.split(r"^## ", text, flags=re.MULTILINE)
    sections = {}
    for part in parts:
        title, _, body = part.partition("\n")
        sections[title.strip()] = body.strip()
    missing = [s for s in SECTIONS if s not in sections]
    if missing:
        raise ValueError(f"CraneEnv's docstring lacks the sections {missing}")
    return summary.strip(), sections


def myst(text: str) -> str:
    """reST inline markup of the docstrings as MyST: roles ``:class:`x``` as ``{class}`x```; pipes in a table's code escaped."""
    text = re.sub(r":(\w+):`([^`]+)`", r"{py:\1}`\2`", text)
    out = []
    for line in text.splitlines():
        if line.startswith("|"):
            # GFM splits table cells at every unescaped pipe, code spans included.
            line = re.sub(r"``.*?``|`[^`]*`", lambda m: m.group(0).replace("|", "\\|"), line)
        out.append(line)
    return "\n".join(out)


def rust_structs() -> dict[str, dict[str, tuple[str, str]]]:
    """Every ``pub struct`` of the Rust core: field -> (type, doc comment)."""
    structs: dict[str, dict[str, tuple[str, str]]] = {}
    for path in sorted((ROOT / "env" / "src").rglob("*.rs")):
        for match in re.finditer(r"^pub struct (\w+) \{\n(.*?)^\}", path.read_text(), flags=re.MULTILINE | re.DOTALL):
            fields, doc = {}, []
            for line in match.group(2).splitlines():
                stripped = line.strip()
                if stripped.startswith("///"):
                    doc.append(stripped[3:].strip())
                elif m := re.match(r"pub (\w+): (.+),$", stripped):
                    fields[m.group(1)] = (m.group(2), " ".join(doc))
                    doc = []
                elif not stripped.startswith("#["):
                    doc = []
            structs[match.group(1)] = fields
    return structs


def field_docs() -> dict[str, str]:
    """The doc comment of every config key (dotted), from the Rust structs, walked from the config's root."""
    structs, docs = rust_structs(), {}

    def walk(struct: str, prefix: str) -> None:
        for name, (kind, doc) in structs.get(struct, {}).items():
            key = f"{prefix}{name}"
            docs[key] = doc
            inner = re.sub(r"^Option<(.+)>$", r"\1", kind)
            if inner in structs:
                walk(inner, f"{key}.")

    walk(ROOT_STRUCT, "")
    return docs


def preset_comments(preset: str) -> dict[str, str]:
    """The end-of-line comments of the preset file and its bases, by dotted key (the preset's own over its base's)."""
    document = tomlkit.parse(cranegym.preset_text(preset))
    comments = preset_comments(str(document["base"])) if "base" in document else {}

    def walk(table: Any, prefix: str) -> None:
        for key, item in table.items():
            comment = item.trivia.comment.lstrip("# ").strip() if hasattr(item, "trivia") else ""
            if isinstance(item, tomlkit.items.Table) and not (set(item) <= DISTRIBUTIONS):
                walk(item, f"{prefix}{key}.")
            elif comment:
                comments[f"{prefix}{key}"] = comment

    walk(document, "")
    return comments


def header_comment(preset: str) -> str:
    """The comment block that opens a preset file."""
    lines = []
    for line in cranegym.preset_text(preset).splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("# "))
    return " ".join(lines)


def value(v: Any) -> str:
    """A config value as TOML writes it inline."""
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def rows(config: dict[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """The config's parameters as (dotted key, value), a distribution being one value."""
    for key, v in config.items():
        if isinstance(v, dict) and not (v.keys() <= DISTRIBUTIONS) or (isinstance(v, dict) and not v):
            yield from rows(v, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", v


def cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def parameter_table(config: dict[str, Any], keys: list[tuple[str, Any]], docs: dict[str, str], comments: dict[str, str]) -> list[str]:
    lines = ["| parameter | value | meaning |", "|---|---|---|"]
    for key, v in keys:
        meaning = docs.get(key, "")
        # The preset's comment where it says more than the field's doc (often it is only the unit).
        if key in comments and comments[key] not in meaning:
            meaning = f"{meaning} *Preset:* {comments[key]}".strip()
        lines.append(f"| `{key}` | `{cell(value(v))}` | {cell(meaning)} |")
    return lines


def section_keys(config: dict[str, Any], section: str) -> list[tuple[str, Any]]:
    """The parameters directly under a dotted section (``task``: its own scalars, not its sub-tables)."""
    node: Any = config
    for part in section.split("."):
        node = node[part]
    if section == "task":
        return [(f"task.{k}", v) for k, v in node.items() if not isinstance(v, dict) or v.keys() <= DISTRIBUTIONS]
    return list(rows(node, f"{section}."))


def spaces(env_id: str, preset: str) -> tuple[gym.Env[Any, Any], int, list[str]]:
    """The env ``env_id`` builds on ``preset``, its number of actions and its observation entries' names (the Rust core's)."""
    env = gym.make(env_id, config=preset)
    names = _native.Batch(preset, 1).observation_names
    shape = env.action_space.shape
    assert shape is not None  # a Box
    return env, shape[0], names


def action_table(config: dict[str, Any], size: int) -> list[str]:
    axes = ["slew", "trolley", "hoist"][:size]
    units = {"slew": "rad/s", "trolley": "m/s", "hoist": "m/s"}
    lines = ["| Num | Action | at ±1 |", "|---|---|---|"]
    for k, axis in enumerate(axes):
        lines.append(f"| {k} | {axis} speed reference | ±{config['drives'][axis]['max_speed']:.4g} {units[axis]} |")
    return lines


def observation_table(names: list[str]) -> list[str]:
    return ["| Num | Observation |", "|---|---|", *(f"| {k} | `{name}` |" for k, name in enumerate(names))]


def id_page(env_id: str, loadable: list[str], docs: dict[str, str]) -> str:
    spec = gym.spec(env_id)
    default = spec.kwargs["config"]
    summary, sections = docstring_sections(cranegym.CraneEnv.__doc__ or "")
    env, actions, names = spaces(env_id, default)
    config = cranegym.load_config(default)
    name = page_name(env_id)
    presets = ", ".join(f"[`{p}`](presets/{p}.md)" + (" (default)" if p == default else "") for p in loadable)
    lines = [
        f"# {name}",
        "",
        summary,
        "",
        "| | |",
        "|---|---|",
        f"| Id | `{env_id}` |",
        f"| Action space | `{env.action_space}` |",
        f"| Observation space | `{env.observation_space}` |",
        f'| Make | `gym.make("{env_id}")` |',
        f'| Vector | `gym.make_vec("{env_id}", num_envs=64, vectorization_mode="vector_entry_point")` |',
        f"| Presets it loads (`config=`) | {presets} |",
        f"| Control period | {config['sim']['dt']} s |",
        "",
    ]
    tables = {
        "Action Space": [
            f"The actions of the default preset, [`{default}`](presets/{default}.md):",
            "",
            *action_table(config, actions),
        ],
        "Observation Space": ["The entries of the default preset, by the Rust core's names:", "", *observation_table(names)],
        "Version History": [
            "The version covers every preset the id loads; see [the versioning policy](../reference/versioning.md) "
            "and [the changelog](../reference/changelog.md)."
        ],
    }
    for title in SECTIONS:
        lines += [f"## {title}", "", sections[title], ""]
        if title in tables:
            lines += [*tables[title], ""]
    env.close()
    return "\n".join(lines)


def preset_page(preset: str, docs: dict[str, str]) -> str:
    loaders = [env_id for env_id in ids()]
    config = cranegym.load_config(preset)
    comments = preset_comments(preset)
    env, actions, names = spaces(loaders[0], preset)
    makes = [
        f'gym.make("{env_id}")' if gym.spec(env_id).kwargs["config"] == preset else f'gym.make("{env_id}", config="{preset}")'
        for env_id in loaders
    ]
    links = ", ".join(f"[`{env_id}`](../{page_name(env_id)}.md)" for env_id in loaders)
    lines = [
        f"# Preset `{preset}`",
        "",
        f"{config['description']}.",
        "",
        "## Description",
        "",
        header_comment(preset),
        "",
        f"Loaded by {links}: the env is the same whichever id loads it.",
        "",
        "## Action Space",
        "",
        f'`{env.action_space}` (with `task={{"axes": "all"}}` 3 axes), speed references as fractions of each drive\'s top speed:',
        "",
        *action_table(config, actions),
        "",
        "## Observation Space",
        "",
        f"`{env.observation_space}`, every entry scaled and clipped to [-1, 1] (definitions on the id pages):",
        "",
        *observation_table(names),
        "",
    ]
    for title, sections in PRESET_SECTIONS.items():
        lines += [f"## {title}", ""]
        for section in sections:
            lines += [f"`[{section}]`:", "", *parameter_table(config, section_keys(config, section), docs, comments), ""]
    lines += [
        "## Arguments",
        "",
        "```python",
        "import gymnasium as gym",
        "import cranegym",
        "",
        *(f"env = {make}" for make in makes),
        "```",
        "",
        "Every parameter below can be overridden by keyword, a section as a dict or a dotted key "
        '(`gym.make(id, config=..., task={"time_limit": 30.0})`).',
        "",
        "## Parameters",
        "",
    ]
    for section in ("crane", "drives", "sim", "disturbance"):
        lines += [f"`[{section}]`:", "", *parameter_table(config, list(rows(config[section], f"{section}.")), docs, comments), ""]
    lines += [
        "## Version History",
        "",
        "This preset's results are covered by the version of every id that loads it ("
        + ", ".join(f"`{env_id}`" for env_id in loaders)
        + "): [the versioning policy](../../reference/versioning.md).",
        "",
    ]
    env.close()
    return "\n".join(lines)


def index_page(loadable: list[str]) -> str:
    lines = [
        "# Environments",
        "",
        "Every id builds the same environment class, {py:class}`cranegym.CraneEnv`, on its default preset; "
        "`config=` loads another preset (or a TOML file) under the same id and version.",
        "",
        "| id | default preset | action space | observation space |",
        "|---|---|---|---|",
    ]
    for env_id in ids():
        env = gym.make(env_id)
        default = gym.spec(env_id).kwargs["config"]
        page, preset = f"[`{env_id}`]({page_name(env_id)}.md)", f"[`{default}`](presets/{default}.md)"
        lines.append(f"| {page} | {preset} | `{env.action_space}` | `{env.observation_space}` |")
        env.close()
    lines += ["", "```{toctree}", ":hidden:", "", *(page_name(i) for i in ids()), *(f"presets/{p}" for p in loadable), "```", ""]
    lines += ["Presets: " + ", ".join(f"[`{p}`](presets/{p}.md)" for p in loadable) + ".", ""]
    return "\n".join(lines)


def generate(app: Any = None) -> None:
    """Writes ``docs/environments/`` afresh."""
    shutil.rmtree(OUT, ignore_errors=True)
    (OUT / "presets").mkdir(parents=True)
    loadable, docs = cranegym.presets(), field_docs()
    (OUT / "index.md").write_text(index_page(loadable))
    for env_id in ids():
        (OUT / f"{page_name(env_id)}.md").write_text(id_page(env_id, loadable, docs))
    for preset in loadable:
        (OUT / "presets" / f"{preset}.md").write_text(preset_page(preset, docs))


def setup(app: Any) -> dict[str, Any]:
    app.connect("builder-inited", generate)
    return {"parallel_read_safe": True}


if __name__ == "__main__":
    generate()
