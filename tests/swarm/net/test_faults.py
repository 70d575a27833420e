import pytest

from swarm.net.faults import Fault, FaultSpecError, parse_fault


def test_every_form_parses():
    assert parse_fault("kill:robot2@10") == Fault("kill", "robot2", 10)
    assert parse_fault("stop:robot1@5:2.5s") == Fault("stop", "robot1", 5, 2.5)
    assert parse_fault("restart:robot0@3").robot == 0
    assert parse_fault("kill:world@7") == Fault("kill", "world", 7)
    assert parse_fault("kill:recorder@7").target == "recorder"
    assert parse_fault("garbage:all@1") == Fault("garbage", "all", 1)
    assert parse_fault("garbage:robot/1/obs@2").target == "robot/1/obs"
    assert parse_fault("drop:vbin:0.3") == Fault("drop", "vbin", value=0.3)
    assert parse_fault("delay:vbin:50").value == 50
    assert str(parse_fault("stop:robot1@5:2s")) == "stop:robot1@5:2s"


@pytest.mark.parametrize("spec", ["kill:robot@1", "kill:robot1", "stop:robot1@2", "stop:robot1@2:0s",
                                  "restart:world@3", "drop:vbin:1.5", "explode:robot1@2", "garbage:a b@1",
                                  "kill:robot9@1", ""])
def test_bad_specs_name_the_problem(spec):
    with pytest.raises(FaultSpecError) as e:
        parse_fault(spec, robots=4)
    assert "--fault" in str(e.value) and "\n" not in str(e.value)
