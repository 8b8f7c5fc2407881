"""Bounded property-based fuzz of the API against its own OpenAPI document (schemathesis).

Every operation gets a few generated requests (valid and invalid); each answer
must be no server error and must match the document: status codes, content
types, headers and JSON schemas. (Driven through Hypothesis directly:
schemathesis's pytest plugin does not support this pytest.)
"""

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

EXAMPLES = 8

# A schema-valid upload is still refused when its bytes are not a usable photo or rig session (checked by
# decoding and unpacking, which a schema cannot express), so "valid data is accepted" does not hold for them;
# a photo check is refused when its free-text 'method' names no installed method (the list is /methods').
EXCLUDED = {"createJob": [positive_data_acceptance], "createRigSession": [positive_data_acceptance],
            "checkPhoto": [positive_data_acceptance]}


def _operations(url):
    schema = schemathesis.openapi.from_url(url + "/api/v1/openapi.json")
    return [result.ok() for result in schema.get_all_operations()]


def test_every_operation_matches_the_document(server):
    operations = _operations(server.url)
    assert len(operations) >= 11
    failures = []
    for operation in operations:
        @given(case=operation.as_strategy())
        @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                  suppress_health_check=list(HealthCheck))
        def check(case):
            case.call_and_validate(timeout=60, excluded_checks=EXCLUDED.get(operation.definition.raw.get("operationId"), []))

        try:
            check()
        except Exception as error:  # collect every operation's failure, then report them together
            failures.append(f"{operation.method.upper()} {operation.path}: {error}")
    if failures:
        pytest.fail("\n\n".join(failures))
