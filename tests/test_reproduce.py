"""The reproduction engine (vegasim.reproduce): stages keyed by the content of their inputs, skipped,
re-run, committed, resumed after a real kill; the report's two renderings; the command's input checks.

Toy stages stand for the paper's: they are cheap and their outputs are known, so each property is
checked exactly. The paper's stages end to end (``vega reproduce --quick``, its kill-and-resume and
its one-changed-input checks) are tests/test_reproduce_e2e.py, a CI step of its own.
"""
import importlib.util
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from vegasim.reproduce import (MANIFEST, WORK, Stage, output_lock, plan_stages, read_manifest, run_stages,
                               source_digest)
from vegasim.reproduce._html import Figure, Heading, Para, Table, render_html, render_markdown

ROOT = pathlib.Path(__file__).resolve().parent.parent


class Toy:
    """A pipeline: ``a`` writes x, ``b`` reads a's output and writes x + 1, ``c`` writes y."""

    def __init__(self, x=1, y=2):
        self.x, self.y = x, y
        self.calls: list[str] = []

    def stages(self):
        def a(ctx):
            self.calls.append("a")
            ctx.path("a/a.txt").write_text(f"{self.x}\n")

        def b(ctx):
            self.calls.append("b")
            v = int(ctx.upstream("a/a.txt").read_text())
            ctx.path("b/b.txt").write_text(f"{v + 1}\n")
            return {"b": v + 1}

        def c(ctx):
            self.calls.append("c")
            ctx.path("c/c.txt").write_text(f"{self.y}\n")

        return [Stage("a", "writes x", a, inputs=lambda t: {"x": t.x}, outputs=("a/a.txt",)),
                Stage("b", "x + 1", b, needs=("a",), outputs=("b/b.txt",)),
                Stage("c", "writes y", c, inputs=lambda t: {"y": t.y}, outputs=("c/c.txt",))]

    def run(self, out, **kw):
        return run_stages(self.stages(), out, self, code="code-1", progress=False, log=lambda s: None, **kw)


def test_unchanged_inputs_skip_every_stage(tmp_path):
    toy = Toy()
    s1 = toy.run(tmp_path)
    assert s1.status == {"a": "ran", "b": "ran", "c": "ran"} and s1.ok
    assert (tmp_path / "b/b.txt").read_text() == "2\n"
    s2 = toy.run(tmp_path)
    assert s2.status == {"a": "skipped", "b": "skipped", "c": "skipped"}
    assert toy.calls == ["a", "b", "c"]  # nothing ran the second time
    rec = read_manifest(tmp_path)["stages"]["b"]
    assert rec["summary"] == {"b": 2} and set(rec["outputs"]) == {"b/b.txt"}
    assert not (tmp_path / WORK).exists()  # the staging area is gone once every stage finished


def test_a_changed_input_reruns_its_stage_and_dependents_only(tmp_path):
    toy = Toy()
    toy.run(tmp_path)
    toy.x, toy.calls = 5, []
    s = toy.run(tmp_path)
    assert s.status == {"a": "ran", "b": "ran", "c": "skipped"}
    assert toy.calls == ["a", "b"]
    assert s.why["a"] == "inputs changed: x" and s.why["b"] == "inputs changed: a's outputs"
    assert (tmp_path / "b/b.txt").read_text() == "6\n"


def test_code_change_reruns_everything(tmp_path):
    toy = Toy()
    toy.run(tmp_path)
    s = run_stages(toy.stages(), tmp_path, toy, code="code-2", progress=False, log=lambda s: None)
    assert set(s.status.values()) == {"ran"} and s.why["c"] == "inputs changed: code or package versions"


def test_upstream_with_identical_outputs_does_not_rerun_downstream(tmp_path):
    toy = Toy()
    toy.run(tmp_path)

    def a_same(ctx):  # a new definition of a (another input) whose output is the same
        ctx.path("a/a.txt").write_text("1\n")

    st = toy.stages()
    st[0] = Stage("a", "writes x", a_same, inputs=lambda t: {"x": 1, "other": 3}, outputs=("a/a.txt",))
    toy.calls = []
    s = run_stages(st, tmp_path, toy, code="code-1", progress=False, log=lambda s: None)
    assert s.status["a"] == "ran" and s.status["b"] == "skipped"  # content, not time stamps


def test_an_edited_or_deleted_output_reruns_its_stage(tmp_path):
    toy = Toy()
    toy.run(tmp_path)
    (tmp_path / "c/c.txt").write_text("999\n")
    (tmp_path / "a/a.txt").unlink()
    toy.calls = []
    s = toy.run(tmp_path)
    assert s.status == {"a": "ran", "b": "skipped", "c": "ran"}
    assert s.why["c"] == s.why["a"] == "outputs missing or edited"
    assert (tmp_path / "c/c.txt").read_text() == "2\n"


def test_a_file_no_longer_written_is_removed(tmp_path):
    toy = Toy()
    st = toy.stages()

    def c2(ctx):
        ctx.path("c/c.txt").write_text("2\n")
        ctx.path("c/extra.txt").write_text("old\n")

    st[2] = Stage("c", "writes y", c2, inputs=lambda t: {"y": 2}, outputs=("c/c.txt",))
    run_stages(st, tmp_path, toy, code="code-1", progress=False, log=lambda s: None)
    assert (tmp_path / "c/extra.txt").is_file()
    run_stages(toy.stages(), tmp_path, toy, code="code-2", progress=False, log=lambda s: None)  # c.txt only
    assert not (tmp_path / "c/extra.txt").exists()


def test_a_failed_stage_keeps_the_others_work(tmp_path):
    toy = Toy()
    st = toy.stages()

    def bad(ctx):
        ctx.path("a/a.txt").write_text("half")
        raise ValueError("a field is wrong")

    st[0] = Stage("a", "writes x", bad, inputs=lambda t: {"x": 1})
    s = run_stages(st, tmp_path, toy, code="code-1", progress=False, log=lambda s: None)
    assert s.status == {"a": "failed", "b": "not run", "c": "ran"} and not s.ok
    assert s.why["a"] == "ValueError: a field is wrong"
    assert not (tmp_path / "a/a.txt").exists()  # nothing of a failed stage is committed
    assert "a" not in read_manifest(tmp_path)["stages"]


def test_a_stage_that_does_not_write_its_declared_output_fails(tmp_path):
    toy = Toy()
    st = toy.stages()
    st[2] = Stage("c", "writes y", lambda ctx: None, outputs=("c/c.txt",))
    s = run_stages(st, tmp_path, toy, code="code-1", progress=False, log=lambda s: None)
    assert s.status["c"] == "failed" and "did not write c/c.txt" in s.why["c"]


def test_redo_and_only(tmp_path):
    toy = Toy()
    toy.run(tmp_path)
    toy.calls = []
    s = toy.run(tmp_path, redo=["c"])
    assert s.status == {"a": "skipped", "b": "skipped", "c": "ran"} and s.why["c"] == "--redo"
    toy.x, toy.calls = 7, []
    s = toy.run(tmp_path, only=["c"])
    assert toy.calls == []  # a changed, but only c was asked for (and it is up to date)
    assert s.status["a"] == "skipped" and s.why["a"].startswith("not selected")
    with pytest.raises(ValueError, match="--only nope: no such stage"):
        toy.run(tmp_path, only=["nope"])


def test_a_stage_that_does_not_apply_and_its_dependents_are_na(tmp_path):
    toy = Toy()
    st = toy.stages()
    st[0] = Stage("a", "writes x", st[0].run, inputs=st[0].inputs, applies=lambda t: "no such data")
    s = run_stages(st, tmp_path, toy, code="code-1", progress=False, log=lambda s: None)
    assert s.status == {"a": "n/a", "b": "n/a", "c": "ran"} and s.ok
    assert s.why["a"] == "no such data"


def test_plan_says_what_would_run(tmp_path):
    toy = Toy()
    assert [p[1] for p in plan_stages(toy.stages(), tmp_path / "new", toy, "code-1")] == \
        ["will run", "after upstream", "will run"]
    toy.run(tmp_path)
    toy.y = 3
    plan = plan_stages(toy.stages(), tmp_path, toy, "code-1")
    assert plan == [("a", "up to date", ""), ("b", "up to date", ""), ("c", "will run", "inputs changed: y")]


def test_one_writer_per_folder(tmp_path):
    with output_lock(tmp_path):
        with pytest.raises(ValueError, match="another vega reproduce is writing there"):
            Toy().run(tmp_path)
    Toy().run(tmp_path)  # released


_KILLED = """
import json, pathlib, sys, time
from vegasim.reproduce import Stage, run_stages

out, n = pathlib.Path(sys.argv[1]), int(sys.argv[2])

def records(ctx):
    # appends one record per step to its own (private) file and resumes from it, as a campaign does
    f = ctx.work / "runs.jsonl"
    done = len(f.read_text().splitlines()) if f.is_file() else 0
    with open(f, "a") as fh:
        for i in range(done, n):
            fh.write(json.dumps({"i": i, "v": i * i}) + "\\n")
            fh.flush()
            time.sleep(0.05)
    rows = [json.loads(x) for x in f.read_text().splitlines()]
    ctx.path("table.json").write_text(json.dumps(rows))
    return {"started_at": done}

s = run_stages([Stage("records", "slow records", records, outputs=("table.json",), private=("runs.jsonl",))],
               out, None, code="c", progress=False)
print(json.dumps({"status": s.status, "summary": s.records["records"].summary}))
"""


def test_a_killed_stage_resumes_from_its_own_records(tmp_path):
    script = tmp_path / "pipeline.py"
    script.write_text(_KILLED)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "killed"
    p = subprocess.Popen([sys.executable, str(script), str(out), "40"], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    f = out / WORK / "records" / "runs.jsonl"
    deadline = time.time() + 60
    while time.time() < deadline and not (f.is_file() and len(f.read_text().splitlines()) >= 10):
        time.sleep(0.02)
    os.killpg(p.pid, signal.SIGKILL)  # kill -9: no handler runs
    p.wait()
    n_killed = len(f.read_text().splitlines())
    assert 10 <= n_killed < 40
    assert "records" not in read_manifest(out)["stages"]  # not committed: it counts as not done
    assert not (out / "table.json").exists()
    again = subprocess.run([sys.executable, str(script), str(out), "40"], env=env, capture_output=True, text=True,
                           check=True)
    res = json.loads(again.stdout.splitlines()[-1])
    assert res["status"] == {"records": "resumed"}
    assert res["summary"]["started_at"] == n_killed  # from its records, not from the start
    clean = [{"i": i, "v": i * i} for i in range(40)]  # what an uninterrupted run writes
    assert json.loads((out / "table.json").read_text()) == clean


def test_interrupt_stops_with_the_stage_kept_for_the_resume(tmp_path):
    toy = Toy()
    st = toy.stages()

    def interrupted(ctx):
        ctx.path("c/c.txt").write_text("partial")
        raise KeyboardInterrupt

    st[2] = Stage("c", "writes y", interrupted, inputs=lambda t: {"y": 2}, private=("c.txt",))
    lines = []
    s = run_stages(st, tmp_path, toy, code="code-1", progress=False, log=lines.append)
    assert s.interrupted == "c" and s.status["c"] == "interrupted" and not s.ok
    assert "the same command resumes here" in lines[-1]
    assert (tmp_path / WORK / "c" / "c" / "c.txt").is_file()  # kept for the resume


# ----------------------------------------------------------------------------- digests of inputs


def test_source_digest_follows_code_not_documentation(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "m.py").write_text('"""Doc."""\n\ndef f(x):\n    """Doc of f."""\n    return x + 1  # a comment\n')
    d0 = source_digest([pkg])
    (pkg / "m.py").write_text('"""Another doc."""\n\n\ndef f(x):\n    # reworded\n    return x + 1\n')
    assert source_digest([pkg]) == d0
    (pkg / "m.py").write_text('"""Doc."""\n\ndef f(x):\n    return x + 2\n')
    assert source_digest([pkg]) != d0
    assert source_digest([pkg], exclude=["pkg/m.py"]) == source_digest([tmp_path / "nothing"])


def test_the_code_digest_leaves_out_the_missions_scripts(tmp_path):
    """A bundled mission's ``derive_tables.py`` writes that mission's data, which the mission digest
    holds: its code in the stages' code digest would re-run every stage of every mission. A module
    of the package still counts; a ``.py`` file that is not a mission script is not left out."""
    from vegasim.reproduce._run import _NOT_IN_DIGEST

    pkg = tmp_path / "vegasim"
    (pkg / "missions" / "other-like").mkdir(parents=True)
    (pkg / "m.py").write_text("def f(x):\n    return x + 1\n")
    script = pkg / "missions" / "other-like" / "derive_tables.py"
    script.write_text("SHAPE = [1.0, 0.5]\n")
    d0 = source_digest([pkg], exclude=_NOT_IN_DIGEST)
    script.write_text("SHAPE = [1.0, 0.4, 0.2]\n")
    assert source_digest([pkg], exclude=_NOT_IN_DIGEST) == d0
    (pkg / "missions_util.py").write_text("X = 1\n")  # a sibling name, not under missions/
    assert source_digest([pkg], exclude=_NOT_IN_DIGEST) != d0


def test_mission_digest_keeps_the_legacy_weights_apart(tmp_path):
    import vegasim
    from vegasim.design import save_legacy_weights
    from vegasim.mission import mission_folder
    from vegasim.reproduce import mission_inputs

    src = mission_folder("vv05-like")
    folder = tmp_path / "m"
    shutil.copytree(src, folder, ignore=shutil.ignore_patterns("__pycache__"))
    d0 = mission_inputs(vegasim.load_mission(src))
    d1 = mission_inputs(vegasim.load_mission(folder))
    assert d1 == d0  # by content, not by path
    w = json.loads((folder / "legacy_weights.json").read_text())
    w["points"][4]["weights"]["z_max"] *= 1.05  # t = 50 s
    tmp = tmp_path / "w.json"
    tmp.write_text(json.dumps(w))
    save_legacy_weights(vegasim.load_mission(folder), tmp)  # recalibrated weights, registered
    d2 = mission_inputs(vegasim.load_mission(folder))
    assert d2["mission"] == d0["mission"] and d2["legacy_weights"] != d0["legacy_weights"]
    toml = folder / "mission.toml"
    toml.write_text(toml.read_text().replace("z_max = { value = 500.0", "z_max = { value = 501.0"))
    assert mission_inputs(vegasim.load_mission(folder))["mission"] != d0["mission"]


# ----------------------------------------------------------------------------- the report's renderings


def _png(path: pathlib.Path) -> None:
    from matplotlib.figure import Figure as MplFigure

    fig = MplFigure(figsize=(2, 1))
    fig.add_subplot().plot([0, 1], [0, 1])
    fig.savefig(path, dpi=50)


def test_markdown_and_html_say_the_same(tmp_path):
    _png(tmp_path / "f.png")
    (tmp_path / "t.csv").write_text("a\n1\n")
    blocks = [Heading(1, "Title"), Para("see [the table](t.csv) and `code` and **bold** and *a title*"),
              Table(["a", "b|c"], [["1", "x | y"]], "caption"), Figure("f.png", "Fig. 2: a line", "fig-2")]
    md = render_markdown(blocks)
    assert "| a | b\\|c |" in md and "| 1 | x \\| y |" in md  # pipes in cells escaped
    assert "![Fig. 2: a line](f.png)" in md and '<a id="fig-2"></a>' in md
    page = render_html(blocks, tmp_path, "Title")
    assert page.count("<img ") == 1 and 'src="data:image/png;base64,' in page
    assert '<a href="t.csv">the table</a>' in page and "<code>code</code>" in page
    assert "<strong>bold</strong>" in page and "<em>a title</em>" in page
    assert "<script" not in page and "http" not in page  # one file, nothing fetched
    missing = render_html([Figure("nope.png", "Fig. 3")], tmp_path, "T")
    assert "missing figure nope.png" in missing


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def dump_dom(html_path: pathlib.Path, tmp_path: pathlib.Path) -> str:
    """The page's DOM after load, with a verdict per image and per link written into it by an
    inline script (headless Debian chromium with the flags this machine's closed network needs)."""
    probe = html_path.with_name("_probe_" + html_path.name)
    page = html_path.read_text()
    script = textwrap.dedent("""
        <script>
        window.addEventListener('load', function () {
          var out = [];
          document.querySelectorAll('img').forEach(function (im, i) {
            out.push('IMG ' + i + ' ' + (im.complete && im.naturalWidth > 0 ? 'ok' : 'broken') + ' '
                     + im.naturalWidth + 'x' + im.naturalHeight);
          });
          document.querySelectorAll('a[href]').forEach(function (a) {
            var h = a.getAttribute('href');
            if (h.charAt(0) === '#') {
              out.push('ANCHOR ' + h + ' ' + (document.getElementById(h.slice(1)) ? 'ok' : 'broken'));
            } else {
              out.push('LINK ' + h);
            }
          });
          var pre = document.createElement('pre');
          pre.id = 'probe';
          pre.textContent = out.join('\\n');
          document.body.appendChild(pre);
        });
        </script>""")
    probe.write_text(page.replace("</body>", script + "</body>"))
    profile = tmp_path / f"chromium-profile-{time.time_ns()}"
    profile.mkdir()
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--virtual-time-budget=5000", "--dump-dom", probe.resolve().as_uri()]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    finally:
        probe.unlink()
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout


def check_page_in_browser(html_path: pathlib.Path, tmp_path: pathlib.Path, n_images: int) -> None:
    """Every image of the page renders and every link resolves (anchors in the page, files beside it)."""
    import re

    dom = dump_dom(html_path, tmp_path)
    probe = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert probe, "the probe script did not run"
    lines = probe.group(1).splitlines()
    imgs = [ln for ln in lines if ln.startswith("IMG ")]
    assert len(imgs) == n_images and all(" ok " in ln for ln in imgs), imgs
    bad = [ln for ln in lines if ln.startswith("ANCHOR ") and not ln.endswith(" ok")]
    bad += [ln for ln in lines if ln.startswith("LINK ")
            and not (html_path.parent / ln.split(" ", 1)[1].replace("&amp;", "&")).exists()]
    assert not bad, bad


@pytest.mark.skipif(_chromium() is None, reason="no chromium installed (.ci/run installs Debian's chromium)")
def test_the_html_renders_in_a_browser(tmp_path):
    _png(tmp_path / "f.png")
    (tmp_path / "t.csv").write_text("a\n1\n")
    blocks = [Heading(1, "Title"), Para("[contents](#section) · [a file](t.csv)"), Heading(2, "Section"),
              Figure("f.png", "Fig. 2", "fig-2"), Para("[back to the figure](#fig-2)")]
    (tmp_path / "report.html").write_text(render_html(blocks, tmp_path, "Title"))
    check_page_in_browser(tmp_path / "report.html", tmp_path, 1)
    # the check can fail: a broken image and a dangling anchor are seen
    (tmp_path / "bad.html").write_text('<html><body><img src="data:image/png;base64,AAAA"><a href="#none">x</a>'
                                       "</body></html>")
    with pytest.raises(AssertionError):
        check_page_in_browser(tmp_path / "bad.html", tmp_path, 1)


# ----------------------------------------------------------------------------- the command's input checks


@pytest.mark.parametrize("args, msg", [
    (["--controller", "mine"], "--controller mine: expected LABEL=GAINS.csv"),
    (["--controller", "mine=/nonexistent.csv"], "--controller mine=/nonexistent.csv: no such gains file"),
    (["--controller", "baseline=README.md"], "the label must be"),
    (["--only", "nope"], "--only nope: no such stage (see vega reproduce --plan)"),
    (["--redo", "nope"], "--redo nope: no such stage (see vega reproduce --plan)"),
    (["--mission", "nope"], "nope"),
    (["--scheduler", "tcp://127.0.0.1:9"], "--scheduler tcp://127.0.0.1:9: cannot connect"
     if importlib.util.find_spec("distributed") else "--scheduler: needs dask.distributed"),
])
def test_bad_input_is_one_line_and_exit_2_before_any_work(tmp_path, capsys, args, msg):
    from vegasim.cli import main

    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0], err
    assert not (out / MANIFEST).exists()  # nothing computed


def test_plan_lists_every_stage_without_writing(tmp_path, capsys):
    from vegasim.cli import main

    out = tmp_path / "out"
    assert main(["reproduce", "--quick", "--out", str(out), "--plan"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["mission", "will", "run"]
    assert any(ln.startswith("campaigns-compare ") for ln in lines) and not out.exists()
