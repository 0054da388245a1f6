"""The grasp state's text for RViz (executive.state_display)."""
from vs_grasping.executive.state_display import MESSAGE_CHARS, state_text


def test_an_active_request_shows_the_class_the_state_and_how_it_got_there():
    text = state_text(True, "bottle", "VISUAL_SERVO", "CHECK_TAGS", "tags_seen",
                      "servoing  to g\n", 1)
    assert text.splitlines() == ["grasp bottle: VISUAL_SERVO  (after CHECK_TAGS: tags_seen)",
                                 "recoveries: 1", "servoing to g"]


def test_idle_and_long_messages():
    assert state_text(False, "", "", "", "", "", 0) == "grasp_manager: idle"
    text = state_text(False, "cup", "", "GO_TO_RESTING", "succeeded", "x" * 500, 0)
    head, msg = text.splitlines()
    assert head == "grasp_manager: idle (last: GO_TO_RESTING -> succeeded)"
    assert len(msg) == MESSAGE_CHARS and msg.endswith("...")
