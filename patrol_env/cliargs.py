"""Conventions shared by every ``patrol-env`` subcommand: help layout and list arguments.

* :class:`Parser` / :class:`HelpFormatter`: help that shows each option's default and marks
  the required ones; descriptions keep their line breaks.
* :func:`parse_seeds`: the one meaning of ``--seeds``: ``N`` (seeds 0..N-1), ``A-B`` (A..B
  inclusive) or a comma list ``1,4,7``.
* :func:`parse_set` / :func:`parse_value`: ``--set FIELD=VALUE`` flags, the same on every
  command that runs episodes (``run``, ``study``, ``demo``, ``train``, ``evaluate``).
* :func:`parse_ids`: comma lists of vertex ids (``--start-vertices 30,0,12``).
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
                out.append(
                    textwrap.fill(
                        " ".join(x.strip() for x in lines),
                        width,
                        initial_indent=indent,
                        subsequent_indent=indent,
                    )
                )
        return "\n\n".join(out)

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.required and action.option_strings:
            text += " (required)"
        default = action.default
        if (
            "%(default)" not in text
            and default is not None
            and default is not False
            and default is not argparse.SUPPRESS
            and default != []
        ):
            shown = ",".join(map(str, default)) if isinstance(default, (list, tuple)) else None
            text += f" (default: {shown})" if shown is not None else " (default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose help uses :class:`HelpFormatter` (and so do its subparsers).

    An unknown option is reported by the subcommand it was given to (with that subcommand's
    usage), with "did you mean" suggestions from its options; an invalid choice suggests the
    close choices."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            target = self._subcommand_parser(ns)
            target.error(target.unrecognized_message(extras))
        return ns

    def _subcommand_parser(self, ns: argparse.Namespace) -> Parser:
        """The parser of the subcommand ``ns`` ran (nested ones too), else this one."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                sub = action.choices.get(getattr(ns, action.dest, None) or "")
                if isinstance(sub, Parser):
                    return sub._subcommand_parser(ns)
        return self

    def unrecognized_message(self, extras: list[str]) -> str:
        """ "unrecognized arguments: ..." with the close option names of this parser."""
        import difflib

        options = [o for o in self._option_string_actions if o.startswith("--")]
        hints = []
        for x in extras:
            if x.startswith("-"):
                close = difflib.get_close_matches(x.split("=", 1)[0], options, n=2, cutoff=0.6)
                if close:
                    hints.append(f"{x.split('=', 1)[0]}: did you mean {' or '.join(close)}?")
        return f"unrecognized arguments: {' '.join(extras)}" + (
            f" ({'; '.join(hints)})" if hints else ""
        )

    def _check_value(self, action: argparse.Action, value) -> None:
        if (
            action.choices is not None
            and value not in action.choices
            and isinstance(value, str)
            and not isinstance(action, argparse._SubParsersAction)
        ):
            import difflib

            close = difflib.get_close_matches(value, [str(c) for c in action.choices], n=2)
            if close:
                choices = ", ".join(map(repr, action.choices))
                raise argparse.ArgumentError(
                    action,
                    f"invalid choice: {value!r}; did you mean "
                    f"{' or '.join(map(repr, close))}? "
                    f"(choose from {choices})",
                )
        super()._check_value(action, value)


def parse_value(text: str):
    """A ``--set FIELD=VALUE`` value: none, true/false, an int, a float, a comma list (a tuple)
    or text.  Numbers joined by colons are one tuple of a list of tuples:
    ``300:2,1100:4`` is ``((300, 2), (1100, 4))`` and ``300:2`` is ``((300, 2),)`` (a
    ``failures`` schedule; ``anomaly_schedule`` as ``T:V:ON``)."""
    t = text.strip()
    low = t.lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    if ":" in t and _colon_numbers(t):
        return tuple(tuple(parse_value(y) for y in x.split(":")) for x in t.split(",") if x.strip())
    if "," in t:
        return tuple(parse_value(x) for x in t.split(",") if x.strip())
    for conv in (int, float):
        try:
            return conv(t)
        except ValueError:
            pass
    return t


def _colon_numbers(text: str) -> bool:
    """True when every comma item of ``text`` is numbers joined by colons (``300:2``)."""
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        try:
            [float(y) for y in item.split(":")]
        except ValueError:
            return False
    return True


class ArgumentError(ValueError):
    """A command-line value that cannot be parsed (reported as one line, exit code 2)."""


def parse_set(items: Iterable[str] | None, flag: str = "--set") -> dict:
    """``--set FIELD=VALUE`` flags as ``{field: value}`` (values by :func:`parse_value`): each
    field a PatrolConfig field (an unknown one gets "did you mean"), none given twice."""
    from dataclasses import fields

    from patrol_env.config import RENAMED_OPTIONS, PatrolConfig, unknown_options_message

    known = {f.name for f in fields(PatrolConfig)}
    accepted = known | set(RENAMED_OPTIONS)  # a saved command line's former names still load
    out: dict = {}
    for item in items or []:
        if "=" not in item:
            raise ArgumentError(f"{flag} expects FIELD=VALUE, got {item!r}")
        k, v = (x.strip() for x in item.split("=", 1))
        if k not in accepted:
            raise ArgumentError(f"{flag} {item}: {unknown_options_message([k], known)}")
        if k in out:
            raise ArgumentError(f"{flag} {item}: {k} is given twice")
        out[k] = parse_value(v)
    return out


def parse_ids(text: str | None, flag: str, words: tuple[str, ...] = ()):
    """A comma list of vertex ids (``30,0,12``) as a tuple, or one of ``words`` (such as
    ``default``, ``random``) as given; None when the flag is absent."""
    if text is None:
        return None
    t = str(text).strip()
    if t.lower() in words:
        return t.lower()
    try:
        return tuple(int(x) for x in t.replace(",", " ").split())
    except ValueError:
        alts = "".join(f"'{w}', " for w in words)
        raise ArgumentError(
            f"{flag}: expected {alts}or vertex ids like '30,0,12', got {text!r}"
        ) from None


def parse_seeds(text: str, flag: str = "--seeds") -> tuple[int, ...]:
    """``20`` (seeds 0..19), ``5-9`` (5..9) or ``1,4,7``: non-negative, at least one, at most
    ``MAX_SEEDS`` (checked before the seeds are listed)."""
    from patrol_env.validate import MAX_SEEDS

    too_many = f"{flag} {text}: more than MAX_SEEDS = {MAX_SEEDS} seeds"
    t = str(text).strip()
    try:
        if "," in t:
            seeds = tuple(int(x) for x in t.split(",") if x.strip())
        elif "-" in t.lstrip("-"):
            a, b = t.rsplit("-", 1) if t.startswith("-") else t.split("-", 1)
            if int(b) < int(a):
                raise ArgumentError(f"{flag} {text}: the range A-B needs A <= B")
            if int(b) - int(a) + 1 > MAX_SEEDS:
                raise ArgumentError(too_many)
            seeds = tuple(range(int(a), int(b) + 1))
        else:
            n = int(t)
            if n < 1:
                raise ArgumentError(f"{flag} {text}: N must be >= 1 (seeds 0..N-1)")
            if n > MAX_SEEDS:
                raise ArgumentError(too_many)
            seeds = tuple(range(n))
    except ValueError as e:
        if isinstance(e, ArgumentError):
            raise
        raise ArgumentError(
            f"{flag}: expected N (seeds 0..N-1), A-B or a comma list, got {text!r}"
        ) from None
    if not seeds:
        raise ArgumentError(f"{flag} {text}: no seeds")
    if len(seeds) > MAX_SEEDS:
        raise ArgumentError(too_many)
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
