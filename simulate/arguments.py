"""Messages that name the argument they concern, spelt by whoever shows them.

A library error or warning that a user fixes through one argument (``fs=``,
``max_samples=``, ``shaft_hz=``) carries that argument's name as data: an
:class:`ArgumentText` is the message as the library spells it (``"no fs= given"``), and
it keeps the argument, its value and a template, so that a command line shows the same
sentence with its own spelling (``"no --fs given"``) through :func:`spelled`, without
rewriting text. Exceptions carry it as their message (``exc.args[0]``) or, for
:class:`features.readers.RecordingError`, as ``exc.problem``; ``exc.argument`` names it.

Every layer uses this module (it imports nothing of the project).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: Where a template names its argument (a character no message holds: file-derived text
#: enters messages through ``repr``, which escapes it).
MARK = "\x00"


def _library(argument: str, value: str | None) -> str:
    """The library's spelling of an argument: ``fs=`` or ``format=tdms``."""
    return f"{argument}=" if value is None else f"{argument}={value}"


class ArgumentText(str):
    """A message naming ``argument``; ``str`` of it is the library's spelling.

    Parameters
    ----------
    template : str
        The message, with :data:`MARK` where the argument is named.
    argument : str
        The library's name of the argument (``"fs"``, ``"max_samples"``).
    value : str or None
        The value the message quotes with it (``format=tdms``), or None.

    Examples
    --------
    >>> t = ArgumentText(f"no {MARK} given", "fs")
    >>> str(t), t.spelled({"fs": "--fs"})
    ('no fs= given', 'no --fs given')
    """

    template: str
    argument: str
    value: str | None

    def __new__(cls, template: str, argument: str, value: str | None = None) -> ArgumentText:
        if MARK not in template:
            raise ValueError(f"the template {template!r} does not name its argument")
        self = super().__new__(cls, template.replace(MARK, _library(argument, value)))
        self.template, self.argument, self.value = template, argument, value
        return self

    def spelled(self, flags: Mapping[str, str]) -> str:
        """The message with ``flags[argument]`` (``--fs``) for the argument's name.

        An argument that ``flags`` lacks keeps the library's spelling.
        """
        flag = flags.get(self.argument)
        if flag is None:
            return str(self)
        return self.template.replace(MARK, flag if self.value is None else f"{flag} {self.value}")

    def within(self, before: str = "", after: str = "") -> ArgumentText:
        """This message with text around it (``"row 3: "``), still naming its argument."""
        return ArgumentText(before + self.template + after, self.argument, self.value)

    def one_line(self) -> ArgumentText:
        """This message with its whitespace runs collapsed to single spaces."""
        return ArgumentText(" ".join(self.template.split()), self.argument, self.value)

    def __reduce__(self) -> tuple[Any, ...]:  # to worker processes and back
        return (ArgumentText, (self.template, self.argument, self.value))


def text_of(obj: Any) -> str:
    """The message of an exception or a text, an :class:`ArgumentText` where it is one.

    An exception's message is its ``problem`` (:class:`features.readers.RecordingError`)
    or its only argument.
    """
    if isinstance(obj, BaseException):
        problem = getattr(obj, "problem", None)
        if isinstance(problem, ArgumentText):
            return problem
        if len(obj.args) == 1 and isinstance(obj.args[0], ArgumentText):
            return obj.args[0]
        return str(obj)
    return obj if isinstance(obj, str) else str(obj)


def prefixed(before: str, obj: Any) -> str:
    """``before`` and the message of ``obj`` (an exception or a text), still naming its argument."""
    text = text_of(obj)
    return text.within(before) if isinstance(text, ArgumentText) else before + text


def spelled(obj: Any, flags: Mapping[str, str]) -> str:
    """The message of ``obj`` (an exception or a text) with the arguments spelt as ``flags``.

    Parameters
    ----------
    obj : BaseException or str
        An error or a warning; one that carries an :class:`ArgumentText` is spelt anew,
        any other is its ``str``. A :class:`features.readers.RecordingError` keeps its
        ``path: `` prefix.
    flags : mapping of str to str
        The command line's spelling of the library's argument names
        (``{"fs": "--fs", "shaft_hz": "--rpm"}``).
    """
    text = text_of(obj)
    if not isinstance(text, ArgumentText):
        return text
    out = text.spelled(flags)
    path = getattr(obj, "path", None)
    if isinstance(obj, BaseException) and getattr(obj, "problem", None) is text and path:
        out = f"{path}: {out}"
    return out
