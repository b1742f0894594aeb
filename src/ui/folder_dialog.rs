//! The system's folder dialog on a named thread (rfd's portal dialog blocks),
//! with its answer read back in a later frame; where no dialog exists it
//! answers `None` and the typed path beside it is what counts.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError};

/// A "Choose…" button's dialog: open or not.
#[derive(Default)]
pub struct FolderDialog(Option<Receiver<Option<PathBuf>>>);

impl FolderDialog {
    /// True while the dialog is open.
    #[must_use]
    pub fn is_open(&self) -> bool {
        self.0.is_some()
    }

    /// Opens the dialog (a repaint follows its answer).
    pub fn open(&mut self, ctx: &egui::Context) {
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let ctx = ctx.clone();
        let spawned = std::thread::Builder::new()
            .name("folder-dialog".into())
            .spawn(move || {
                let _ = tx.send(rfd::FileDialog::new().pick_folder());
                ctx.request_repaint();
            });
        if spawned.is_ok() {
            self.0 = Some(rx);
        }
    }

    /// Writes the picked folder into `field` once the dialog has answered.
    pub fn poll(&mut self, field: &mut String) {
        let Some(rx) = &self.0 else { return };
        match rx.try_recv() {
            Ok(picked) => {
                if let Some(p) = picked {
                    *field = p.display().to_string();
                }
                self.0 = None;
            }
            Err(TryRecvError::Disconnected) => self.0 = None,
            Err(TryRecvError::Empty) => {}
        }
    }

    /// The "Choose…" button: opens the dialog when clicked (disabled while open).
    pub fn button(&mut self, ui: &mut egui::Ui, hover: &str) {
        if ui
            .add_enabled(!self.is_open(), egui::Button::new("Choose…"))
            .on_hover_text(hover)
            .clicked()
        {
            self.open(ui.ctx());
        }
    }
}
