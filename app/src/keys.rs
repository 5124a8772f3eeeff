//! Keyboard shortcuts, after the habits of labelling tools (Label Studio, CVAT, Rerun), and the
//! help overlay that lists them.

use egui::{Key, Modifiers};
use volt_core::labels::schema::SegmentKind;

/// What a shortcut does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    TogglePlay,
    /// Frames to move (negative: back).
    Step(i64),
    Home,
    End,
    Undo,
    Redo,
    DeleteSegment,
    SetKind(SegmentKind),
    Split,
    MergeWithNext,
    AcceptSelected,
    ToggleLoop,
    Faster,
    Slower,
    TogglePreview,
    /// Replay the preview's plan in physics.
    ReplayPhysics,
    Save,
    ToggleHelp,
    /// Escape: close the help, clear the selection.
    Dismiss,
}

/// The shortcuts as the help overlay lists them.
pub const SHORTCUTS: &[(&str, &str)] = &[
    ("Space", "play / pause"),
    ("Left / Right arrow", "previous / next frame"),
    ("Shift + Left / Right", "10 frames back / forward"),
    ("Home / End", "first / last frame"),
    ("[ / ]", "slower / faster playback (0.25×–4×)"),
    ("1 / 2", "make the selected segment speed-up / maintain-speed"),
    ("S", "split the human lane at the playhead"),
    ("M", "merge the selected segment with the next"),
    ("Delete / Backspace", "delete the selected segment (its frames go to its neighbour)"),
    ("A", "accept the selected proposed segment into the human lane"),
    ("L", "loop the selected segment (again: stop looping)"),
    ("P", "accelerated preview on / off"),
    ("R", "replay the preview's plan in physics"),
    ("Ctrl + Z", "undo"),
    ("Ctrl + Shift + Z / Ctrl + Y", "redo"),
    ("Ctrl + S", "save the human lane"),
    ("drag a boundary", "move it (human lane)"),
    ("click a segment", "select it and put the playhead there"),
    ("Ctrl + wheel / wheel", "zoom / pan the time axis"),
    ("? or H", "this help"),
    ("Esc", "close the help, clear the selection"),
];

/// The kinds the number keys choose, in order.
pub const KIND_KEYS: [(Key, SegmentKind); 2] =
    [(Key::Num1, SegmentKind::SpeedUp), (Key::Num2, SegmentKind::MaintainSpeed)];

/// The actions of the keys pressed this frame. Call only when no text field has the focus.
pub fn actions(input: &egui::InputState) -> Vec<Action> {
    let mut out = Vec::new();
    for event in &input.events {
        let egui::Event::Key { key, pressed: true, modifiers, .. } = event else { continue };
        if let Some(action) = action_of(*key, *modifiers) {
            out.push(action);
        }
    }
    for event in &input.events {
        if let egui::Event::Text(text) = event {
            if text == "?" {
                out.push(Action::ToggleHelp);
            }
        }
    }
    out
}

fn action_of(key: Key, m: Modifiers) -> Option<Action> {
    let command = m.command || m.ctrl;
    Some(match key {
        Key::Z if command && m.shift => Action::Redo,
        Key::Z if command => Action::Undo,
        Key::Y if command => Action::Redo,
        Key::S if command => Action::Save,
        _ if command => return None,
        Key::Space => Action::TogglePlay,
        Key::ArrowLeft => Action::Step(if m.shift { -10 } else { -1 }),
        Key::ArrowRight => Action::Step(if m.shift { 10 } else { 1 }),
        Key::Home => Action::Home,
        Key::End => Action::End,
        Key::Delete | Key::Backspace => Action::DeleteSegment,
        Key::S => Action::Split,
        Key::M => Action::MergeWithNext,
        Key::A => Action::AcceptSelected,
        Key::L => Action::ToggleLoop,
        Key::P => Action::TogglePreview,
        Key::R => Action::ReplayPhysics,
        Key::H => Action::ToggleHelp,
        Key::OpenBracket => Action::Slower,
        Key::CloseBracket => Action::Faster,
        Key::Escape => Action::Dismiss,
        _ => return KIND_KEYS.iter().find(|(k, _)| *k == key).map(|(_, kind)| Action::SetKind(*kind)),
    })
}

/// Draws the help overlay (with the renderer, when known); returns false when it was closed.
pub fn help_window(ctx: &egui::Context, renderer: Option<&str>) -> bool {
    let mut open = true;
    egui::Window::new("Keyboard shortcuts").open(&mut open).collapsible(false).resizable(false).show(ctx, |ui| {
        egui::Grid::new("shortcuts").striped(true).show(ui, |ui| {
            for (keys, what) in SHORTCUTS {
                ui.strong(*keys);
                ui.label(*what);
                ui.end_row();
            }
        });
        if let Some(renderer) = renderer {
            ui.separator();
            ui.label(egui::RichText::new(format!("drawn with {renderer}")).weak());
        }
    });
    open
}

#[cfg(test)]
mod tests {
    use super::*;
    use wasm_bindgen_test::wasm_bindgen_test;

    #[wasm_bindgen_test(unsupported = test)]
    fn keys_map_to_actions() {
        let ctrl = Modifiers { ctrl: true, command: true, ..Default::default() };
        let ctrl_shift = Modifiers { shift: true, ..ctrl };
        assert_eq!(action_of(Key::Z, ctrl), Some(Action::Undo));
        assert_eq!(action_of(Key::Z, ctrl_shift), Some(Action::Redo));
        assert_eq!(action_of(Key::Y, ctrl), Some(Action::Redo));
        assert_eq!(action_of(Key::S, ctrl), Some(Action::Save));
        assert_eq!(action_of(Key::S, Modifiers::NONE), Some(Action::Split));
        assert_eq!(action_of(Key::ArrowLeft, Modifiers::SHIFT), Some(Action::Step(-10)));
        assert_eq!(action_of(Key::Num1, Modifiers::NONE), Some(Action::SetKind(SegmentKind::SpeedUp)));
        assert_eq!(action_of(Key::Num2, Modifiers::NONE), Some(Action::SetKind(SegmentKind::MaintainSpeed)));
        assert_eq!(action_of(Key::Q, ctrl), None);
        assert_eq!(action_of(Key::Q, Modifiers::NONE), None);
    }
}
