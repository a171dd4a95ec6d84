"""``taskvet report`` end to end on a small spec: files, exit codes, mutants, --set, --pdf."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from tests.paths import ROOT
from verify.report import validate

TINY = Path(__file__).with_name("tiny.yaml")


def taskvet(*args: str) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("taskvet")
    return subprocess.run(
        [str(exe), *args], capture_output=True, text=True, cwd=ROOT, timeout=300
    )


def test_report_writes_every_file_and_runs_mutants(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = taskvet("report", str(TINY), "--out", str(out), "--fuzz-budget", "40", "--pdf")
    assert res.returncode == 0, res.stdout + res.stderr
    for name in ("report.json", "index.html", "junit.xml", "results.sarif", "report.pdf"):
        assert (out / name).is_file(), name
        assert f"wrote {out / name}" in res.stdout
    assert (out / "report.pdf").read_bytes()[:5] == b"%PDF-"
    data = json.loads((out / "report.json").read_text())
    assert validate(data) == []
    rep = data["reproducibility"]
    assert rep["command"] == ["taskvet", "report", str(TINY), "--out", str(out),
                              "--fuzz-budget", "40", "--seed", "0", "--pdf"]
    assert rep["fuzz_budget"] == 40 and data["fuzzing"]["traces"] == 40
    commit = rep["taskvet"]["commit"]  # a commit of this checkout (HEAD may move meanwhile)
    assert isinstance(commit, str) and len(commit) == 40
    kind = subprocess.run(["git", "cat-file", "-t", commit], capture_output=True, text=True,
                          cwd=ROOT, check=False)
    assert kind.stdout.strip() == "commit", kind.stderr
    assert rep["dependencies"]["jinja2"] and rep["python"]["version"].startswith("3.")
    m = data["mutation"]
    assert m["status"] == "run" and m["total"] == 14
    survivors = {s["name"] for s in m["survivors"]}
    assert "boundary_go_0" in survivors  # the suite does not pin the go boundary
    assert m["killed"] + len(m["equivalent"]) + len(survivors) == m["total"]
    kinds = {a["kind"] for a in data["anomalies"]}
    assert {"mutant", "traceability"} <= kinds  # H2 has no requirement
    # the proxy cannot replay this task: said, not faked
    (run,) = data["replay"]["runs"]
    assert run["status"] == "not run" and "pick-and-place" in run["reason"]
    assert "pass: 3 hold" in res.stdout


def test_set_seeds_a_bug_exit_1_and_sarif_result(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res = taskvet("report", str(TINY), "--out", str(out), "--fuzz-budget", "40", "--set",
                  "T=0.2", "--no-progress")
    assert res.returncode == 1, res.stdout + res.stderr
    data = json.loads((out / "report.json").read_text())
    assert data["reproducibility"]["sets"] == ["T=0.2"]
    assert data["reproducibility"]["command"][-2:] == ["--set", "T=0.2"]
    prop = next(p for p in data["properties"] if p["name"] == "moves_only_when_confident")
    assert prop["verdict"] == "fails"
    assert prop["evidence"]["fuzzing"]["status"] == "violated"  # the fuzzer finds it too
    sarif = json.loads((out / "results.sarif").read_text())
    (result,) = [r for r in sarif["runs"][0]["results"] if not r["ruleId"].startswith("taskvet/")]
    line = TINY.read_text().splitlines().index("  - name: moves_only_when_confident") + 1
    assert result["locations"][0]["physicalLocation"]["region"]["startLine"] == line
    # relative to a base that the log names, so code scanning maps it to the repository file
    where = result["locations"][0]["physicalLocation"]["artifactLocation"]
    base = sarif["runs"][0]["originalUriBaseIds"][where["uriBaseId"]]["uri"]
    assert not where["uri"].startswith("file:") and base + where["uri"] == TINY.resolve().as_uri()


def test_spec_and_usage_errors_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(TINY.read_text().replace("hazards: [H1]", "hazards: [H9]"))
    res = taskvet("report", str(bad), "--out", str(tmp_path / "o"))
    assert res.returncode == 2
    (line,) = [x for x in res.stderr.splitlines() if x.startswith(str(bad))]
    assert line.startswith(f"{bad}:") and "unknown hazard 'H9'" in line
    assert "@ $.requirements.R1.hazards[0]" in line
    assert not (tmp_path / "o").exists()
    res = taskvet("report", str(TINY))
    assert res.returncode == 2 and "--out" in res.stderr
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o"), "--perception", "nope.pt")
    assert res.returncode == 2 and "nope.pt" in res.stderr
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o"), "--perception-data",
                  "trials.jsonl")
    assert res.returncode == 2 and "needs --perception MODEL" in res.stderr
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o"), "--perception",
                  str(TINY), "--perception-data", "nope.jsonl")
    assert res.returncode == 2 and "nope.jsonl" in res.stderr
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o"), "--fuzz-budget", "-1")
    assert res.returncode == 2


def test_vacuous_property_and_a_spec_without_hazards(tmp_path: Path) -> None:
    import xml.etree.ElementTree as ET

    from automaton import load
    from verify.report import build_report, write_report

    text = TINY.read_text()
    text = text[: text.index("hazards:")]  # no hazard analysis at all
    text = text.replace("    requirement: R1\n", "")
    text = text.replace(
        "  - name: can_stop\n",
        "  - name: never_triggered\n    response: {if: alpha > 1, then: state == Stop, "
        "within: 0 ticks}\n  - name: can_stop\n",
    )
    spec = tmp_path / "plain.yaml"
    spec.write_text(text)
    out = tmp_path / "out"
    data = build_report(load(spec), out, fuzz_budget=20, mutants=False)
    write_report(data, out)
    assert validate(data) == []
    assert data["hazards"] == [] and data["traceability"]["rows"] == []
    assert data["traceability"]["properties_without_requirement"] == [
        "moves_only_when_confident", "stops_when_unsure", "never_triggered", "can_stop"]
    assert data["summary"]["verdict"] == "findings"  # vacuous is a finding
    sarif = json.loads((out / "results.sarif").read_text())
    (result,) = [r for r in sarif["runs"][0]["results"] if not r["ruleId"].startswith("taskvet/")]
    assert result["ruleId"] == "never_triggered" and result["level"] == "warning"
    assert "codeFlows" not in result  # nothing to show: the trigger never happens
    case = next(c for c in ET.parse(out / "junit.xml").getroot().iter("testcase")
                if c.get("name") == "never_triggered")
    failure = case.find("failure")
    assert failure is not None and failure.get("type") == "vacuous"
    assert "its 'if' can never hold" in (failure.get("message") or "")


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
                          cwd=repo, capture_output=True, text=True, timeout=60,
                          check=True).stdout.strip()


def test_the_spec_version_is_its_own_repository_commit_and_path(tmp_path: Path) -> None:
    """The spec's version, not only taskvet's: its path and commit in the repository it lives
    in, whether it has uncommitted changes; outside a repository, its sha256."""
    repo = tmp_path / "specs-repo"
    (repo / "safety").mkdir(parents=True)
    spec = repo / "safety" / "tiny.yaml"
    spec.write_text(TINY.read_text())
    _git(repo, "init", "-q")
    _git(repo, "add", "safety/tiny.yaml")
    _git(repo, "commit", "-q", "-m", "spec")
    commit = _git(repo, "rev-parse", "HEAD")

    def report(path: Path, out: str) -> tuple[dict[str, Any], str, dict[str, Any]]:
        res = taskvet("report", str(path), "--out", str(tmp_path / out), "--fuzz-budget", "0",
                      "--no-mutants", "--no-progress")
        assert res.returncode == 0, res.stdout + res.stderr
        data = json.loads((tmp_path / out / "report.json").read_text())
        html = " ".join((tmp_path / out / "index.html").read_text().split())
        sarif = json.loads((tmp_path / out / "results.sarif").read_text())
        return data["identification"]["spec"], html, sarif["runs"][0]

    found, html, run = report(spec, "clean")
    assert found["repository"] == {"root": repo.resolve().as_posix(), "path": "safety/tiny.yaml",
                                   "commit": commit, "tracked": True, "dirty": False}
    assert f"<code>safety/tiny.yaml</code> at commit <code>{commit}</code>" in html
    assert run["originalUriBaseIds"]["%SRCROOT%"]["uri"] == repo.resolve().as_uri() + "/"
    assert run["artifacts"][0]["location"]["uri"] == "safety/tiny.yaml"
    spec.write_text(spec.read_text() + "# edited\n")
    found, html, _ = report(spec, "edited")
    assert found["repository"]["dirty"] is True
    assert "with uncommitted changes" in html
    outside = tmp_path / "loose" / "tiny.yaml"
    outside.parent.mkdir()
    outside.write_text(TINY.read_text())
    found, html, _ = report(outside, "loose")
    assert found["repository"] is None
    assert f"not in a git repository; identified by its sha256 <code>{found['sha256']}" in html


def test_mutants_over_workers_give_the_same_report(tmp_path: Path) -> None:
    sections = []
    for workers in ("1", "2"):
        out = tmp_path / workers
        res = taskvet("report", str(TINY), "--out", str(out), "--fuzz-budget", "40",
                      "--workers", workers, "--no-progress")
        assert res.returncode == 0, res.stdout + res.stderr
        data = json.loads((out / "report.json").read_text())
        assert "--workers" not in data["reproducibility"]["command"]  # the same report
        sections.append((data["mutation"], data["anomalies"]))
    assert sections[0] == sections[1]
    assert sections[0][0]["status"] == "run" and sections[0][0]["total"] == 14
