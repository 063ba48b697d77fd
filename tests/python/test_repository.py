"""Repository checks: comments and docs cite only paths that exist, no issue numbers in code,
comments or docs, and no function longer than MAX_FUNCTION_LINES in src/, fmu/, tools/, tests/.

Run as a script to list every offender (the longest functions first):

    python tests/python/test_repository.py --report
"""

from __future__ import annotations

import ast
import io
import re
import sys
import tokenize
from pathlib import Path


def _repo_root() -> Path:
    here = Path(__file__).resolve()
    return next(p for p in here.parents if (p / "Cargo.toml").is_file() and (p / "tools").is_dir())


ROOT = _repo_root()
CODE_DIRS = ("src", "fmu", "tools", "tests")
MAX_FUNCTION_LINES = 120
# Folders that are built, fetched or generated, never reviewed source.
SKIP_PARTS = {"target", "out", ".venv", "venv", "__pycache__", "node_modules", ".git"}
CITABLE_TOPS = ("src", "fmu", "tools", "tests", "docs", "modelDescription")
# A repository path: a top-level folder, then path characters; not part of a URL or of a longer path.
PATH_TOKEN = re.compile(r"(?<![\w/.:~-])((?:%s)/[\w./+-]*[\w/])" % "|".join(CITABLE_TOPS))
# Placeholders and patterns, not citations: fmu/<crate>/, tools/armfmu/bench/*.py, fmu/{a,b}.
NOT_A_PATH = re.compile(r"[<>*{}$]")
ISSUE_WORD = re.compile(r"(?<![a-z])issues?[\s_]+#?\d+", re.IGNORECASE)  # also inside identifiers (test_goal_of_issue_N)
ISSUE_HASH = re.compile(r"(?<![\w&#/])#\d{1,4}\b")


def source_files(suffixes=(".rs", ".py", ".c", ".h"), dirs=CODE_DIRS):
    """Reviewed source files under `dirs`, with shell scripts (a shebang, no suffix) under tools/."""
    for top in dirs:
        for p in sorted((ROOT / top).rglob("*")):
            if not p.is_file() or SKIP_PARTS.intersection(p.relative_to(ROOT).parts):
                continue
            if p.suffix in suffixes or (p.suffix in ("", ".sh") and _is_shell(p)):
                yield p


def _is_shell(p: Path) -> bool:
    try:
        with p.open("rb") as f:
            return f.read(2) == b"#!" and b"sh" in f.readline()
    except OSError:
        return False


def _span_end(text: str, i: int):
    """End of the comment, string or char literal starting at text[i], and whether it is a comment;
    None if text[i] starts none of them."""
    n = len(text)
    if text.startswith("//", i):
        end = text.find("\n", i)
        return (n if end < 0 else end), True
    if text.startswith("/*", i):
        depth, j = 1, i + 2
        while j < n and depth:
            step = text.startswith(("/*", "*/"), j)
            depth += text.startswith("/*", j) - text.startswith("*/", j)
            j += 2 if step else 1
        return j, True
    ident_before = i and (text[i - 1].isalnum() or text[i - 1] == "_")
    raw = None if ident_before else re.match(r'[bc]?r(#*)"', text[i:i + 10])
    if raw:  # r"..", r#".."#, br"..": no escapes inside
        end = text.find('"' + raw.group(1), i + len(raw.group(0)))
        return (n if end < 0 else end + 1 + len(raw.group(1))), False
    if text[i] == '"':
        j = i + 1
        while j < n and text[j] != '"':
            j += 2 if text[j] == "\\" else 1
        return j + 1, False
    char = re.match(r"'(?:\\[^']{1,10}|[^\\'])'", text[i:i + 12]) if text[i] == "'" else None
    return (i + len(char.group(0)), False) if char else None


def c_like_split(text: str):
    """Rust or C source as (code with comments and strings blanked, newlines kept; [(line, comment)])."""
    code, found, i = [], [], 0
    while i < len(text):
        span = _span_end(text, i)
        if span is None:
            code.append(text[i])
            i += 1
            continue
        end, is_comment = span
        if is_comment:
            found.append((text.count("\n", 0, i) + 1, text[i:end]))
        code.append(re.sub(r"[^\n]", " ", text[i:end]))
        i = end
    return "".join(code), found


def c_like_comments(text: str):
    """(line, comment text) of every // and /* */ comment of Rust or C source, strings skipped."""
    return c_like_split(text)[1]


def python_comments(text: str):
    """(line, text) of every comment and docstring of Python source."""
    try:
        for tok in tokenize.generate_tokens(io.StringIO(text).readline):
            if tok.type == tokenize.COMMENT:
                yield tok.start[0], tok.string
    except (tokenize.TokenError, SyntaxError):
        pass
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc and node.body:
                yield node.body[0].lineno, doc


def shell_comments(text: str):
    for k, raw in enumerate(text.splitlines(), start=1):
        m = re.search(r"(?:^|\s)(#(?!!).*)$", raw)
        if m and k > 1 or (m and not raw.startswith("#!")):
            yield k, m.group(1)


def comments(path: Path):
    """(line, text) of the comments and doc strings of one source file; a Markdown page is all text."""
    text = path.read_text(encoding="utf-8", errors="replace")
    if path.suffix == ".py":
        return list(python_comments(text))
    if path.suffix in (".rs", ".c", ".h"):
        return c_like_comments(text)
    if path.suffix == ".md":
        return list(enumerate(text.splitlines(), start=1))
    return list(shell_comments(text))


def _crate_dir(path: Path) -> Path:
    """The nearest folder above `path` with a Cargo.toml or pyproject.toml: where its own paths start."""
    return next((p for p in path.parents if (p / "Cargo.toml").is_file() or (p / "pyproject.toml").is_file()), ROOT)


def cited_path_exists(token: str, path: Path) -> bool:
    token = token.rstrip(".")
    return any((base / token).exists() for base in (ROOT, _crate_dir(path), path.parent))


def dangling_paths(files):
    """(file, line, token) of every cited repository path that does not exist."""
    found = []
    for p in files:
        for line, text in comments(p):
            for m in PATH_TOKEN.finditer(text):
                token = m.group(1)
                if NOT_A_PATH.search(text[m.start():m.end() + 1]) or cited_path_exists(token, p):
                    continue
                found.append((p.relative_to(ROOT), line + text.count("\n", 0, m.start()), token))
    return found


def issue_numbers(files):
    """(file, line, text) of issue numbers: the word and a number anywhere, a hash and a number in
    comments and docs."""
    found = []
    for p in files:
        text = p.read_text(encoding="utf-8", errors="replace")
        for m in ISSUE_WORD.finditer(text):
            found.append((p.relative_to(ROOT), text.count("\n", 0, m.start()) + 1, m.group(0)))
        for line, comment in comments(p):
            for m in ISSUE_HASH.finditer(comment):
                found.append((p.relative_to(ROOT), line + comment.count("\n", 0, m.start()), m.group(0)))
    return sorted(set(found))


def python_function_lengths(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name, node.lineno, node.end_lineno - node.lineno + 1


def rust_function_lengths(path: Path):
    """(name, first line, lines) of every `fn` item with a body, by matching its braces."""
    code = c_like_split(path.read_text(encoding="utf-8"))[0]
    for m in re.finditer(r"\bfn\s+([A-Za-z_]\w*)", code):
        body = re.compile(r"[{;]").search(code, m.end())
        # generics and where clauses hold no braces; `;` first means a declaration without a body
        if not body or body.group(0) == ";":
            continue
        depth, j = 0, body.start()
        while j < len(code):
            depth += {"{": 1, "}": -1}.get(code[j], 0)
            if depth == 0:
                break
            j += 1
        first = code.count("\n", 0, m.start()) + 1
        yield m.group(1), first, code.count("\n", 0, j) + 1 - first + 1


def long_functions(files, limit=MAX_FUNCTION_LINES):
    """(lines, file, first line, name) of every function over `limit` lines, longest first."""
    found = []
    for p in files:
        lengths = python_function_lengths(p) if p.suffix == ".py" else rust_function_lengths(p) if p.suffix == ".rs" else ()
        found += [(n, p.relative_to(ROOT), line, name) for name, line, n in lengths if n > limit]
    return sorted(found, key=lambda f: (-f[0], str(f[1]), f[2]))


def doc_pages():
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _listing(found):
    return "\n".join("  " + ":".join(str(x) for x in f) for f in found)


def test_no_dangling_path_citations():
    found = dangling_paths([*source_files(), *doc_pages()])
    assert not found, f"{len(found)} citations of paths that do not exist (file:line:path):\n{_listing(found)}"


def test_no_issue_numbers():
    found = issue_numbers([*source_files(), *doc_pages()])
    assert not found, f"{len(found)} issue numbers (file:line:text):\n{_listing(found)}"


def test_no_function_over_the_line_limit():
    found = long_functions(source_files(suffixes=(".rs", ".py")))
    assert not found, (f"{len(found)} functions over {MAX_FUNCTION_LINES} lines (lines:file:line:name):\n"
                       f"{_listing(found)}")


def test_checks_find_planted_violations(tmp_path, monkeypatch):
    """Each check reports a planted violation (and nothing in a clean file)."""
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "real.rs").write_text("")
    rust = tmp_path / "src" / "planted.rs"
    body = "\n".join(f"    let x{k} = {k};" for k in range(MAX_FUNCTION_LINES))
    planted_issue = "iss" + "ue 12 (" + "#7)"  # spelled in pieces, so this file has none
    rust.write_text(f"// see src/real.rs and src/missing.rs, as of {planted_issue}\nfn long() {{\n{body}\n}}\n"
                    'fn short() { let s = "// src/missing_in_a_string.rs {"; let r = br"\\?\"; }\n')
    py = tmp_path / "src" / "planted.py"
    py.write_text('"""Reads tools/gone.py."""\n\n# https://example.org/src/not_checked.rs\n'
                  "def f():\n" + "\n".join(f"    x{k} = {k}" for k in range(MAX_FUNCTION_LINES)) + "\n")
    assert [t for *_, t in dangling_paths([rust, py])] == ["src/missing.rs", "tools/gone.py"]
    assert [t for *_, t in issue_numbers([rust])] == ["#7", planted_issue[:8]]
    assert [(name, n) for n, _, _, name in long_functions([rust, py])] == [("long", 122), ("f", 121)]
    clean = tmp_path / "src" / "clean.rs"
    clean.write_text("// src/real.rs\nfn f() {}\n")
    assert not dangling_paths([clean]) and not issue_numbers([clean]) and not long_functions([clean])


def test_results_page_has_one_block_per_renderer():
    from armfmu import results_doc

    text = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    names = [m.group("name") for m in results_doc.BLOCK.finditer(text)]
    assert sorted(names) == sorted(results_doc.RENDERERS), names


def test_results_blocks_are_rewritten_and_prose_kept():
    from armfmu import results_doc

    data = {"sweep": {"largest_tracking_step_s": {"fidc": 5e-5, "fidc/jacobi": 2e-5},
                      "runs": [{"config": "fidc", "label": "FIDC"}]}}
    page = "Prose 1.\n<!-- generated:largest-step -->\nstale\n<!-- /generated -->\nProse 2.\n"
    new, missing = results_doc.render(page, data)
    assert not missing
    assert new.startswith("Prose 1.\n<!-- generated:largest-step -->\n| controller |") and new.endswith("Prose 2.\n")
    assert "| FIDC | **50 us** | **20 us** |" in new and "stale" not in new
    kept, missing = results_doc.render(page.replace("largest-step", "sweep"), {})
    assert missing == ["sweep"] and "stale" in kept


def test_results_blocks_match_the_last_main_job():
    """The committed tables say what out/*.json says, when the main job has run here."""
    import pytest
    from armfmu import results_doc

    out = ROOT / "out"
    if not (out / "metrics.json").is_file():
        pytest.skip("no out/metrics.json: tools/run-experiment has not run in this checkout")
    stale = results_doc.update(ROOT / "docs" / "results.md", out, check=True)
    assert not stale, f"docs/results.md differs from out/ in {stale}: run python -m armfmu.results_doc"


def report(top=15):
    """Prints every offender of the three checks; the longest functions first."""
    files = [*source_files(), *doc_pages()]
    for title, found in (("dangling path citations", dangling_paths(files)), ("issue numbers", issue_numbers(files))):
        print(f"{title}: {len(found)}")
        print(_listing(found))
    longest = long_functions(source_files(suffixes=(".rs", ".py")))
    print(f"functions over {MAX_FUNCTION_LINES} lines: {len(longest)} (top {top})")
    print(_listing(longest[:top]))
    return 1 if longest else 0


if __name__ == "__main__":
    if "--report" not in sys.argv[1:]:
        sys.exit(f"usage: python {Path(__file__).name} --report   (or run it with pytest)")
    sys.exit(report())
