"""The generated pages of the documentation site, written into one folder.

``write_generated_pages(target, root)`` writes, from the code and the repository at
``root``:

* ``cli.md``: the command-line reference (:mod:`.cli_reference`);
* ``problem_files.md``: the problem-file keys (:mod:`.problem_reference`);
* ``models/<name>.md``: each model card followed by its parameter schema and build
  options, generated from the model;
* ``tutorials/*.ipynb``: the notebooks (rendered, not executed, by the site).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from ..inputs import problem as problem_reader
from ..problems import load_problem
from ..registry import MODELS, build_model
from ..resources import bundled_problems
from .cli_reference import cli_reference
from .problem_reference import (
    key_table,
    keys_from_readers,
    option_keys,
    parameter_keys,
    problem_file_reference,
)

#: models' pages in this order (then any other registered model)
MODEL_ORDER = ("kite_surf", "kite_acrobat", "kite_flex", "kite_elastic")


def _format_block() -> str:
    """The format overview of the problem loader's docstring."""
    doc = problem_reader.__doc__ or ""
    return doc.split("Format (every key is checked; unknown keys are errors)::", 1)[-1]


def model_page(name: str, root: Path) -> str:
    """A model's page: its model card, then its schema and options (generated)."""
    card = root / "models" / name / "README.md"
    text = card.read_text(encoding="utf-8") if card.exists() else f"# {name}\n"
    model = build_model(name)
    _, options_class = MODELS[name]
    lines = [
        text.rstrip(),
        "",
        "## Parameter schema (generated)",
        "",
        f"Every key of a `{name}` parameter file, from the model's schema "
        '(`Model.parameters`): each value is written `{ value = ..., unit = "..." }` in the '
        "unit given (angles may also be given in `deg`).",
        "",
        *key_table(parameter_keys(model)),
        "",
        "## Build options (generated)",
        "",
        f"The `[model] options` table of a problem file, or the keyword arguments of "
        f'`build_model("{name}", ...)`, from `{options_class.__name__}`.',
        "",
        "| option | type | default |",
        "|---|---|---|",
        *[f"| `{d.key}` | `{d.kind}` | {d.default} |" for d in option_keys(options_class)],
        "",
        "## Outputs (generated)",
        "",
        "| output | size | unit | meaning |",
        "|---|---|---|---|",
        *[
            f"| `{v.name}` | {v.size} | `{v.unit}` | {v.description.replace('|', '/')} |"
            for v in model.outputs
            if not v.name.startswith(("kite", "tether")) or v.name.startswith(("kite1_", "tether1_"))
        ],
        "",
    ]
    if name == "kite_elastic":
        lines += ["Outputs named `kite1_*` and `tether1_*` repeat for every kite and tether.", ""]
    return "\n".join(lines)


def write_generated_pages(target: Path, root: Path) -> list[Path]:
    """Write every generated page under ``target``; returns the files written."""
    target.mkdir(parents=True, exist_ok=True)
    written = []

    def write(rel: str, text: str) -> None:
        path = target / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
        written.append(path)

    write("cli.md", cli_reference())
    write(
        "problem_files.md",
        problem_file_reference(keys_from_readers(load_problem, bundled_problems()), _format_block()),
    )
    names = [m for m in MODEL_ORDER if m in MODELS] + sorted(set(MODELS) - set(MODEL_ORDER))
    for name in names:
        write(f"models/{name}.md", model_page(name, root))
    write(
        "models/index.md",
        "# Models\n\nOne page per model: its model card, then its parameter schema, build options "
        "and outputs generated from the model itself.\n\n```{toctree}\n:maxdepth: 1\n\n"
        + "\n".join(names)
        + "\n```\n",
    )
    notebooks = sorted((root / "notebooks").glob("*.ipynb"))
    for nb in notebooks:
        dest = target / "tutorials" / nb.name
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(nb, dest)
        written.append(dest)
    write(
        "tutorials/index.md",
        "# Tutorials\n\nThe notebooks of `notebooks/`, shown as committed (without outputs; "
        "the test suite runs them). Open them in Jupyter to run them.\n\n```{toctree}\n:maxdepth: 1\n\n"
        + "\n".join(nb.stem for nb in notebooks)
        + "\n```\n",
    )
    return written
