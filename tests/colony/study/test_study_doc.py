"""docs/study.md is its template rendered with docs/study/values.json: its prose cannot drift from its tables."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def regenerate():
    spec = importlib.util.spec_from_file_location("regenerate", ROOT / "studies" / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_page_is_the_template_rendered_with_its_numbers(regenerate):
    values = json.loads((ROOT / "docs" / "study" / "values.json").read_text())
    expected = regenerate.page(values)
    assert (ROOT / "docs" / "study.md").read_text() == expected, (
        "docs/study.md differs from studies/study.md.in rendered with docs/study/values.json: edit the template "
        "and run python studies/regenerate.py --render-only")


# Numbers the prose may state as they are: the paper's stated settings and the method's constants.
# Anything else is a result and must come from a placeholder.
_LITERAL = {"0-9", "1", "2", "3", "4", "5", "6", "7", "10", "16", "20", "50", "60", "100", "500", "1000", "1-5",
            "1000/1000/100", "1-5%", "95%", "2/1024", "0.002", "9,999", "0.0001", "0.05", "5%", "80%", "25%", "93%", "81-90%",
            "0.25", "0.5", "0.2", "300,000", "1,000,000", "3,000,000", "901-910", "2^n", "n", "1", "300"}


def _prose(template: str) -> str:
    text = re.sub(r"\{\{.*?\}\}", " ", template, flags=re.S)
    text = re.sub(r"```.*?```", " ", text, flags=re.S)
    text = re.sub(r"<!--.*?-->", " ", text, flags=re.S)
    text = re.sub(r"`[^`]*`", " ", text)
    text = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith(("|", "![")))
    text = re.sub(r"\b(Sec\.|Sections?|section|eq\.|Figure|Rule|seeds?) \d+(-\d+)?", " ", text)
    return re.sub(r"^#+ \d+\.", " ", text, flags=re.M)


def test_the_prose_states_no_result_by_hand():
    numbers = set(re.findall(r"(?<![\w.])\d[\d,./^%-]*\d%?|(?<![\w.])\d%?", _prose((ROOT / "studies" /
                                                                                      "study.md.in").read_text())))
    typed = {n.rstrip(".,") for n in numbers} - _LITERAL
    assert not typed, f"numbers typed into studies/study.md.in's prose: {sorted(typed)}; use a placeholder"


def test_placeholders_format_findings_as_the_tables_do(regenerate):
    finding = {"effect": 0.7801, "lo": 0.6093, "hi": 0.9384, "p": 0.0137, "p_floor": False, "verdict": "holds",
               "passes": 6, "seeds": 10}
    values = {"s": {"f": finding, "few": ["paper", "bias"], "none": [], "n": 1234.5}}
    text = "{{s.f|x}}; {{s.f|effect}}; {{s.f|p}}; {{s.f|passes}}; {{s.few|list}}; {{s.none|list}}; {{s.n|,.0f}}"
    assert regenerate.render(text, values) == ("0.78x [0.609, 0.938]; 0.78 [0.609, 0.938]; p = 0.0137; 6 of 10 "
                                               "seeds; `paper` and `bias`; none; 1,234")
    assert regenerate.render("{{s.f|pp}}", values) == "78 [61, 94] percentage points"
    assert regenerate.render("{{s.f|p}}", {"s": {"f": {**finding, "p": 1e-4, "p_floor": True}}}) == "p < 0.0001"


def test_a_require_that_no_longer_holds_stops_the_page(regenerate):
    values = {"s": {"f": {"verdict": "holds", "n": 3, "m": 5, "items": []}}}
    assert regenerate.render("It holds.{{require s.f.verdict == holds}}", values) == "It holds."
    assert regenerate.render("{{require s.f.n < s.f.m}}{{require s.f.items == []}}ok", values) == "ok"
    with pytest.raises(regenerate.TemplateError, match="no longer holds.*rewrite the sentence"):
        regenerate.render("It holds.{{require s.f.verdict == reversed}}", values)
    with pytest.raises(regenerate.TemplateError, match="no value 'g'"):
        regenerate.render("{{s.g|x}}", values)


def _finding(verdict, passes=10, kind="as_far", per_seed=None):
    return {"claim": f"claim {verdict}", "kind": kind, "verdict": verdict, "passes": passes, "seeds": 10,
            **({"per_seed": per_seed} if per_seed is not None else {})}


def test_derived_values_list_the_variants_by_verdict_and_the_narrowest_margin(regenerate):
    # Per seed the network travels 0.8 +- 0.01 of the rule controller: equivalent from a 25% margin, and
    # significantly below the rule (two-sided) at every margin where equivalence is not shown.
    per_seed = [[100 * (0.8 + 0.01 * (-1) ** i), 100.0] for i in range(10)]
    variants = {
        "base": {"as": _finding("not significant", 5, per_seed=per_seed), "far": _finding("holds", 9, "farther")},
        "other": {"as": _finding("holds", 10, per_seed=[[100.0, 100.0]] * 10), "far": _finding("not significant", 10, "farther")},
    }
    derived = regenerate.derive({"budget": {"baseline": "base", "variants": variants}})["budget"]
    assert derived["differs"] == {"other": ["claim holds", "claim not significant"]}
    assert derived["holds_under"] == {"as": ["other"], "far": ["base"]}
    assert derived["fails_under"] == {"as": ["base"], "far": ["other"]}
    assert derived["short_of_all"] == {"as": ["base"], "far": ["base"]}
    assert derived["narrowest_margin"]["base"]["as"] == 25
    assert derived["sweep"]["base"]["as"]["20"]["verdict"] == "significantly below"
    assert derived["narrowest_margin"]["other"]["as"] == 5
    assert derived["sweep"]["other"]["as"]["5"]["p"] == pytest.approx(1 / 1024)  # ratio exactly 1: TOST's smallest p
    equivalent = derived["equivalence"]["base"]["as"]
    assert equivalent["effect"] == pytest.approx(0.8) and equivalent["below"] and equivalent["two_sided"]["hi"] <= 0.81
    assert equivalent["lo"] > equivalent["two_sided"]["lo"]  # TOST's 90% lies inside the 95% one
