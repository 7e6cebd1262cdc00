//! File ▸ Open…: a path field with a folder listing, so that opening works the same on every
//! desktop (and under Xvfb) without a platform file dialog. It says what a path is before
//! opening it.

use std::path::{Path, PathBuf};

use crate::video::{Source, classify};

/// The open dialog's state.
pub struct OpenDialog {
    visible: bool,
    path: String,
}

impl Default for OpenDialog {
    fn default() -> Self {
        let here = std::env::current_dir().unwrap_or_else(|_| PathBuf::from("."));
        Self {
            visible: false,
            path: here.display().to_string(),
        }
    }
}

impl OpenDialog {
    /// Shows the dialog from the next frame on.
    pub fn open(&mut self) {
        self.visible = true;
    }

    /// Draws the dialog when it is open; returns the path the user chose to open.
    pub fn show(&mut self, ctx: &egui::Context) -> Option<PathBuf> {
        if !self.visible {
            return None;
        }
        let mut chosen = None;
        let mut visible = true;
        egui::Window::new("Open")
            .open(&mut visible)
            .default_size([520.0, 420.0])
            .show(ctx, |ui| chosen = self.contents(ui));
        self.visible = visible && chosen.is_none();
        chosen
    }

    fn contents(&mut self, ui: &mut egui::Ui) -> Option<PathBuf> {
        ui.label("A run directory, a dataset directory, a .gif, a folder of PNG frames, or DATASET#EPISODE:");
        let mut chosen = None;
        ui.horizontal(|ui| {
            let field = ui.add(
                egui::TextEdit::singleline(&mut self.path)
                    .desired_width(400.0)
                    .hint_text("a path"),
            );
            let enter = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if ui.button("Open").clicked() || enter {
                chosen = Some(PathBuf::from(&self.path));
            }
        });
        let path = PathBuf::from(&self.path);
        ui.label(match classify(&path) {
            Ok(Source::Checkpoint(_)) => "a run: opens its latest checkpoint".to_string(),
            Ok(Source::Dataset(_)) => "a dataset".to_string(),
            Ok(Source::Video(_)) => "a reference video".to_string(),
            Err(e) => format!("{e:#}"),
        });
        ui.separator();
        let dir = if path.is_dir() {
            path.clone()
        } else {
            path.parent().map(Path::to_path_buf).unwrap_or_default()
        };
        egui::ScrollArea::vertical()
            .max_height(300.0)
            .show(ui, |ui| {
                if let Some(parent) = dir.parent()
                    && ui.selectable_label(false, "⬆ ..").clicked()
                {
                    self.path = parent.display().to_string();
                }
                for entry in listing(&dir) {
                    let name = entry.file_name().map(|n| n.to_string_lossy().into_owned());
                    let name = name.unwrap_or_default();
                    let label = if entry.is_dir() {
                        format!("{name}/")
                    } else {
                        name
                    };
                    let response = ui.selectable_label(false, label);
                    if response.double_clicked() {
                        chosen = Some(entry.clone());
                    } else if response.clicked() {
                        self.path = entry.display().to_string();
                    }
                }
            });
        ui.weak("Click to select, double-click to open. Files can also be dropped on the window.");
        chosen
    }
}

/// Folders first, then .gif and .png files, each in name order; hidden entries left out.
fn listing(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
            let visible = name.is_some_and(|n| !n.starts_with('.'));
            let wanted = p.is_dir()
                || p.extension().is_some_and(|e| {
                    e.eq_ignore_ascii_case("gif") || e.eq_ignore_ascii_case("png")
                });
            visible && wanted
        })
        .collect();
    paths.sort_by_key(|p| (!p.is_dir(), p.clone()));
    paths
}
