"""The exception tree: every class is a ProtocolError and the builtin it refines."""

import pytest

from firmware_protocol import errors


@pytest.mark.parametrize(
    ("cls", "builtin"),
    [
        (errors.EncodeError, ValueError),
        (errors.DecodeError, ValueError),
        (errors.ChecksumError, ValueError),
        (errors.UnknownMessageError, LookupError),
        (errors.DecodeTypeError, TypeError),
        (errors.VersionMismatchError, ValueError),
    ],
)
def test_each_error_is_a_protocol_error_and_its_builtin(cls, builtin):
    assert issubclass(cls, errors.ProtocolError)
    assert issubclass(cls, builtin)


def test_checksum_unknown_message_and_decode_type_are_decode_errors():
    assert issubclass(errors.ChecksumError, errors.DecodeError)
    assert issubclass(errors.UnknownMessageError, errors.DecodeError)
    assert issubclass(errors.DecodeTypeError, errors.DecodeError)


def test_every_class_is_drawn_in_the_module_docstring():
    for name in errors.__all__:
        assert name in errors.__doc__


def test_version_mismatch_keeps_expected_and_actual():
    err = errors.VersionMismatchError("other version", expected=1, actual=2)
    assert (err.expected, err.actual, str(err)) == (1, 2, "other version")
