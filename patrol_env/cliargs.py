"""Conventions shared by every ``patrol-env`` subcommand: help layout and list arguments.

* :class:`Parser` / :class:`HelpFormatter`: help that shows each option's default and marks
  the required ones; descriptions keep their line breaks.
* :func:`parse_seeds`: the one meaning of ``--seeds``: ``N`` (seeds 0..N-1), ``A-B`` (A..B
  inclusive) or a comma list ``1,4,7``.
* :func:`split_names`: comma lists of algorithm names that may mix baselines and learned
  models (``--alg CR,ppo:runs/x``), repeated flags concatenated.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable


class HelpFormatter(argparse.HelpFormatter):
    """Appends "(default: X)" to an option's help when it has a default worth showing
    (not None, not False) and "(required)" to required options.  Descriptions are wrapped
    paragraph by paragraph (blank lines separate them); a paragraph with indented lines, such
    as a list of examples, is kept as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        import textwrap

        out = []
        for para in text.strip("\n").split("\n\n"):
            lines = para.splitlines()
            if any(line[:1].isspace() for line in lines):
                out.append("\n".join(indent + line for line in lines))
            else:
                out.append(textwrap.fill(" ".join(x.strip() for x in lines), width,
                                         initial_indent=indent, subsequent_indent=indent))
        return "\n\n".join(out)

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.required and action.option_strings:
            text += " (required)"
        default = action.default
        if ("%(default)" not in text and default is not None and default is not False
                and default is not argparse.SUPPRESS and default != []):
            shown = ",".join(map(str, default)) if isinstance(default, (list, tuple)) else None
            text += f" (default: {shown})" if shown is not None else " (default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose help uses :class:`HelpFormatter` (and so do its subparsers)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


class ArgumentError(ValueError):
    """A command-line value that cannot be parsed (reported as one line, exit code 2)."""


def parse_seeds(text: str, flag: str = "--seeds") -> tuple[int, ...]:
    """``20`` (seeds 0..19), ``5-9`` (5..9) or ``1,4,7``: non-negative, at least one."""
    t = str(text).strip()
    try:
        if "," in t:
            seeds = tuple(int(x) for x in t.split(",") if x.strip())
        elif "-" in t.lstrip("-"):
            a, b = t.rsplit("-", 1) if t.startswith("-") else t.split("-", 1)
            if int(b) < int(a):
                raise ArgumentError(f"{flag} {text}: the range A-B needs A <= B")
            seeds = tuple(range(int(a), int(b) + 1))
        else:
            n = int(t)
            if n < 1:
                raise ArgumentError(f"{flag} {text}: N must be >= 1 (seeds 0..N-1)")
            seeds = tuple(range(n))
    except ValueError as e:
        if isinstance(e, ArgumentError):
            raise
        raise ArgumentError(f"{flag}: expected N (seeds 0..N-1), A-B or a comma list, got "
                            f"{text!r}") from None
    if not seeds:
        raise ArgumentError(f"{flag} {text}: no seeds")
    bad = [s for s in seeds if s < 0]
    if bad:
        raise ArgumentError(f"{flag} {text}: seed {bad[0]} is negative (seeds are >= 0)")
    if len(set(seeds)) != len(seeds):
        raise ArgumentError(f"{flag} {text}: a seed is repeated")
    return seeds


def split_names(values: Iterable[str] | str | None) -> list[str]:
    """Comma-separated names from one or more flag values, in order, without repeats:
    ``["CR,ppo:runs/x", "SEBS"]`` -> ``["CR", "ppo:runs/x", "SEBS"]`` (a model path may not
    contain a comma)."""
    if values is None:
        return []
    if isinstance(values, str):
        values = [values]
    out: list[str] = []
    for v in values:
        out += [x.strip() for x in str(v).split(",") if x.strip()]
    return list(dict.fromkeys(out))
