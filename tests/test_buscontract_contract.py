"""Loading the contract's databases: package data, caching, and the one-line error for a bad DBC."""

import pytest

from buscontract.contract import ContractError, contract_version, dbc_path, load_database, load_dbc


def test_main_and_diag_databases_load_from_package_data():
    main = load_database("tendril")
    diag = load_database("tendril", diag=True)
    assert dbc_path("tendril").name == "tendril.dbc" and dbc_path("tendril").is_file()
    assert {m.name for m in main.messages} >= {"Sync", "EStop", "MotorCommand", "TendonLengths", "Heartbeat"}
    assert [m.name for m in diag.messages] == ["DetectorOutputs"]
    assert all(not m.is_fd for m in main.messages)
    assert all(m.is_fd for m in diag.messages)


def test_load_database_is_cached():
    assert load_database("tendril") is load_database("tendril")
    assert load_database("tendril", diag=True) is not load_database("tendril")


def test_contract_version_matches_the_dbc_attribute():
    assert contract_version(load_database("tendril")) == (1, 1)
    assert contract_version(load_database("tendril", diag=True)) == (1, 1)


def test_signals_keep_the_file_order():
    sync = load_database("tendril").get_message_by_name("MotorCommand")
    assert [s.name for s in sync.signals] == ["u_cmd_1", "u_cmd_2", "u_cmd_3", "MotorCommandCounter",
                                              "MotorCommandCrc"]


MALFORMED = {
    "syntax": 'VERSION ""\nBU_: A\nBO_ 16 Foo 8 A\n SG_ Bar : 0|8@1+ (1,0) [0|255] "" A\n',
    "too_long": 'VERSION ""\nBU_: A\nBO_ 16 Foo: 1 A\n SG_ Bar : 0|12@1+ (1,0) [0|255] "" A\n',
    "overlap": 'VERSION ""\nBU_: A\nBO_ 16 Foo: 1 A\n SG_ Bar : 0|8@1+ (1,0) [0|255] "" A\n'
               ' SG_ Baz : 4|8@1+ (1,0) [0|255] "" A\n',
}


@pytest.mark.parametrize("kind", sorted(MALFORMED))
def test_a_malformed_dbc_gives_one_line_naming_file_and_reason(tmp_path, kind):
    path = tmp_path / f"{kind}.dbc"
    path.write_text(MALFORMED[kind])
    with pytest.raises(ContractError) as caught:
        load_dbc(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ")
    assert "\n" not in message
    assert len(message) > len(f"{path}: ") + 5  # a reason follows the file name


@pytest.mark.parametrize(("kind", "reason"), [("syntax", r"Invalid syntax at line 3"),
                                             ("too_long", r"signal Bar does not fit in message Foo"),
                                             ("overlap", r"Ba[rz]")])
def test_the_reason_is_cantools_own(tmp_path, kind, reason):
    path = tmp_path / f"{kind}.dbc"
    path.write_text(MALFORMED[kind])
    with pytest.raises(ContractError, match=reason):
        load_dbc(path)


def test_a_missing_dbc_names_the_file(tmp_path):
    with pytest.raises(ContractError, match=r"nothere\.dbc: file not found"):
        load_dbc(tmp_path / "nothere.dbc")
    with pytest.raises(ContractError, match=r"octopus\.dbc: file not found"):
        load_database("octopus")


def test_a_bad_robot_name_is_refused():
    with pytest.raises(ContractError, match="packaged contract name"):
        load_database("../etc/passwd")
