"""The one line splitter (issue 16): only \\n, \\r\\n and \\r end a line. Property-tested against
an independent oracle: a character-by-character state machine."""
from __future__ import annotations

from hypothesis import given, strategies as st

from planner.io.textfile import split_lines

BREAKERS_PYTHON_ALSO_USES = "\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029"


def _oracle(text: str) -> list[str]:
    lines, cur, i = [], [], 0
    while i < len(text):
        c = text[i]
        if c == "\r" and i + 1 < len(text) and text[i + 1] == "\n":
            lines.append("".join(cur))
            cur = []
            i += 2
            continue
        if c in "\r\n":
            lines.append("".join(cur))
            cur = []
        else:
            cur.append(c)
        i += 1
    if cur:
        lines.append("".join(cur))
    return lines


@given(st.text(alphabet=st.sampled_from(list("ab \r\n'") + list(BREAKERS_PYTHON_ALSO_USES)), max_size=40))
def test_split_lines_matches_the_state_machine(text):
    assert split_lines(text) == _oracle(text)
    assert "\n".join(split_lines(text)).count("\n") == max(0, len(_oracle(text)) - 1)


def test_u2028_and_nel_do_not_split_lines():
    text = "' comment \u2028 Moves ROBOT #{1,2,3,0,0,0}\nnext\x85still one\n"
    assert split_lines(text) == ["' comment \u2028 Moves ROBOT #{1,2,3,0,0,0}", "next\x85still one"]
    assert len(text.splitlines()) == 4  # what str.splitlines would have done
