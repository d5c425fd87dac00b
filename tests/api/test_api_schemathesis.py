"""Property-based run of schemathesis against the OpenAPI spec of a real server (uvicorn,
the real computation): no 500, no answer outside the documented status codes, content
types, headers and schemas, auth enforced.

"No 500" is a real check: the service answers 4xx only for the client's input (a
ValueError or ValidationError while checking it) and 500 with an error id for anything
else, so a bug that an input reaches fails this test instead of hiding as a 422.

The server runs with a token and small job limits so that the jobs schemathesis manages
to submit are tiny; each operation gets a bounded number of examples (MAX_EXAMPLES, a few
dozen: about 500 test cases, 1 min here) in the examples, fuzzing and stateful phases.
The coverage phase (boundary values of every field, about 1500 requests, 45 s here) is
not bounded by that number and is left out of the suite; it passed when run by hand
(see docs/service.md).

The check ``positive_data_acceptance`` is left out on purpose: a request can match the
schema and still be refused with a 422 naming the problem, because some rules cannot be
written in JSON Schema (an unknown preset name, particles x iterations against the
server's configurable limit, a Gamma whose shape must fit the system, a spec whose
end-effector names one of its own bodies).
"""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

MAX_EXAMPLES = 30


def test_schemathesis_finds_no_server_error_and_no_schema_violation(real_tasks,
                                                                    server_factory,
                                                                    tmp_path):
    server = server_factory(workers=1, env={
        "RELOCATE_TOKEN": "st-token",
        "RELOCATE_MAX_PARTICLES": "12",
        "RELOCATE_MAX_EVALUATIONS": "48",
        "RELOCATE_MAX_ELEMENTS": "64",
        "RELOCATE_EVENTS_MAX_SECONDS": "2",
    })
    st = shutil.which("schemathesis") or shutil.which("st")
    command = ([st] if st else [sys.executable, "-m", "schemathesis.cli"]) + [
        "run", f"{server.url}/openapi.json",
        "--header", "Authorization: Bearer st-token",
        "--checks", "all", "--exclude-checks", "positive_data_acceptance",
        "--phases", "examples,fuzzing,stateful",
        "--max-examples", str(MAX_EXAMPLES), "--seed", "20240601",
        "--request-timeout", "30", "--workers", "2",
    ]
    run = subprocess.run(command, capture_output=True, text=True, timeout=900,
                         cwd=tmp_path)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-8000:]
    summary = out.split("SUMMARY")[-1]
    assert "passed" in summary and "Tested: 12" in summary, summary  # every endpoint
