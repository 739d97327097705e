//! What one frame of the window shows, built with egui from the [`Model`]: the menu bar,
//! the button row, the status line, the dialogs and the scene. Building draws nothing and
//! calls nothing: what the user did comes back as an [`Interaction`] that the event loop
//! (`app.rs`) acts on after painting, with no borrow of the model held.

use egui::{Color32, ColorImage, TextureHandle, TextureOptions};
use grsh_engine::Image;

use crate::worker::Running;
use crate::{Arg, Callback, Dialog, DialogKind, Model};

/// What the user did during one frame, and where the widgets are.
#[derive(Default)]
pub(crate) struct Interaction {
    /// Callbacks to run, in the order their widgets produced them.
    pub pending: Vec<(Callback, Arg)>,
    /// The scene area's size in physical pixels: the size frames are rendered at.
    pub scene_px: Option<(u32, u32)>,
    /// Every widget's rectangle, named `<kind> <label>` (for `GRSH_UI_LAYOUT`).
    pub rects: Vec<(String, egui::Rect)>,
    /// The primary button is dragging over the scene.
    pub dragging: bool,
    /// The status line's Cancel button was clicked.
    pub cancel: bool,
}

/// The scene image as 8-bit RGB, with the same conversion as [`Image::write`] uses for a
/// PNG of its frame (sRGB for a path-traced frame, the course's values for the A4 one).
fn image_to_egui(image: &Image, output: &grsh_engine::OutputSettings) -> ColorImage {
    let options =
        grsh_engine::image::WriteOptions { transfer: output.transfer, exposure: output.exposure, ..Default::default() };
    ColorImage::from_rgb([image.width as usize, image.height as usize], &image.to_rgb8_with(&options))
}

/// The whole window, top to bottom, then the dialogs over the scene. `texture` is the
/// scene's, re-uploaded when the model's image changed; `busy` is the job whose progress the
/// status line shows instead of the status text.
pub(crate) fn build(
    ui: &mut egui::Ui,
    m: &mut Model,
    texture: &mut Option<(u64, TextureHandle)>,
    busy: Option<&Running>,
    fps_text: Option<&str>,
    out: &mut Interaction,
) {
    menu_bar(ui, m, out);
    button_row(ui, m, out);
    status_line(ui, m, busy, fps_text, out);
    dialogs(ui, m, out);
    scene(ui, m, texture, out);
}

fn menu_bar(ui: &mut egui::Ui, m: &Model, out: &mut Interaction) {
    egui::Panel::top("menu").show(ui, |ui| {
        egui::MenuBar::new().ui(ui, |ui| {
            for (title, items) in &m.menus {
                let r = ui.menu_button(title, |ui| {
                    for (label, cb) in items {
                        let r = ui.button(label);
                        out.rects.push((format!("item {label}"), r.rect));
                        if r.clicked() {
                            out.pending.push((cb.clone(), Arg::None));
                            ui.close();
                        }
                    }
                });
                out.rects.push((format!("menu {title}"), r.response.rect));
            }
        });
    });
}

fn button_row(ui: &mut egui::Ui, m: &Model, out: &mut Interaction) {
    egui::Panel::top("buttons").show(ui, |ui| {
        ui.horizontal(|ui| {
            for (label, cb) in &m.buttons {
                let r = ui.button(label);
                out.rects.push((format!("button {label}"), r.rect));
                if r.clicked() {
                    out.pending.push((cb.clone(), Arg::None));
                }
            }
        });
    });
}

fn status_line(ui: &mut egui::Ui, m: &Model, busy: Option<&Running>, fps_text: Option<&str>, out: &mut Interaction) {
    egui::Panel::bottom("status").show(ui, |ui| {
        ui.horizontal(|ui| {
            if let Some(job) = busy {
                let (phase, fraction) = job.progress.snapshot();
                let label = if phase.is_empty() { job.mode.label().to_string() } else { phase };
                ui.label(format!("{}…", label));
                ui.add(egui::ProgressBar::new(fraction).desired_width(160.0).show_percentage());
                let r = ui.button("Cancel");
                out.rects.push(("button Cancel".into(), r.rect));
                out.cancel |= r.clicked();
            } else {
                // One line, cut to fit: a status that grew the panel would
                // shrink the scene and re-render it.
                let line = m.status.lines().next().unwrap_or("");
                let r = ui.add(egui::Label::new(line).truncate());
                out.rects.push((format!("status {line}"), r.rect));
            }
            if let Some(t) = fps_text {
                ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| ui.label(t));
            }
        });
    });
}

fn dialogs(ui: &mut egui::Ui, m: &mut Model, out: &mut Interaction) {
    let mut stacked = 0.0;
    for d in &mut m.dialogs {
        if !d.open {
            continue;
        }
        // Each open dialog starts a title bar lower than the one before, so a
        // second dialog does not hide the first one's title and close button.
        let offset = egui::vec2(-12.0 - stacked, 64.0 + stacked);
        stacked += 28.0;
        let mut open = true;
        let mut close = false;
        // Dialogs start at the top right of the scene, clear of the menu bar and
        // buttons (at the top left they cover both, and their resize margin eats
        // clicks on the menu titles).
        let screen = ui.ctx().content_rect();
        let shown = egui::Window::new(&d.title)
            .open(&mut open)
            .pivot(egui::Align2::RIGHT_TOP)
            .default_pos(screen.right_top() + offset)
            .show(ui.ctx(), |ui| dialog_contents(ui, d, &mut close, out));
        if let Some(w) = shown {
            out.rects.push((format!("dialog {}", d.title), w.response.rect));
        }
        d.open = open && !close;
        if !d.open {
            // Closed while the pointer still held a change (the close button needs a click,
            // so this is rare): the last colour still settles.
            if let DialogKind::Colour { reported, on_release: Some(f), unsettled, .. } = &mut d.kind {
                if std::mem::take(unsettled) {
                    out.pending.push((f.clone(), Arg::Colour(*reported)));
                }
            }
        }
    }
}

/// One dialog's widgets; `close` is set when the dialog's own button closes it.
fn dialog_contents(ui: &mut egui::Ui, d: &mut Dialog, close: &mut bool, out: &mut Interaction) {
    let cb = d.on_change.clone();
    match &mut d.kind {
        DialogKind::Colour { hsva, reported, on_release, unsettled } => {
            let r = ui.scope(|ui| {
                ui.spacing_mut().slider_width = 200.0;
                egui::widgets::color_picker::color_picker_hsva_2d(ui, hsva, egui::widgets::color_picker::Alpha::Opaque)
            });
            // The picker: a saturation-value square over a hue bar, both
            // as wide as a slider, at the picker's left and bottom.
            let p = r.response.rect;
            let bar = ui.spacing().interact_size.y;
            let hue =
                egui::Rect::from_min_max(egui::pos2(p.min.x, p.max.y - bar), egui::pos2(p.min.x + 200.0, p.max.y));
            out.rects.push((format!("picker {}", d.title), p));
            out.rects.push((format!("hue {}", d.title), hue));
            // egui's picker says "changed" on its first frame: its HSV → gamma HSV → HSV round
            // trip is not exact. Only a colour that really moved is a change (1e-4 is far below
            // an 8-bit step), so opening the dialog starts nothing.
            let rgb = hsva.to_rgb();
            if r.inner && rgb.iter().zip(reported.iter()).any(|(a, b)| (a - b).abs() > 1e-4) {
                *reported = rgb;
                *unsettled = true;
                out.pending.push((cb, Arg::Colour(rgb)));
            }
            // Settled: the user let go of the picker (a drag over it holds a button down).
            // A slow re-render waits for this rather than starting on every step of a drag.
            if *unsettled && !ui.input(|i| i.pointer.any_down()) {
                *unsettled = false;
                if let Some(f) = on_release {
                    out.pending.push((f.clone(), Arg::Colour(*reported)));
                }
            }
        }
        DialogKind::Sliders(sliders) => {
            let mut report = false;
            for s in sliders.iter_mut() {
                let r = ui.add(egui::Slider::new(&mut s.value, s.min..=s.max).text(&s.label));
                out.rects.push((format!("slider {}", s.label), r.rect));
                // Report when the user lets go (or types a value), not on
                // every step of a drag: a change may mean growing hair.
                let held = r.is_pointer_button_down_on() || r.dragged() || r.has_focus();
                report |= !held && s.value != s.reported;
            }
            if report {
                for s in sliders.iter_mut() {
                    s.reported = s.value;
                }
                let values = sliders.iter().map(|s| (s.label.clone(), s.value)).collect();
                out.pending.push((cb, Arg::Values(values)));
            }
        }
        DialogKind::Prompt { label, text, button } => {
            ui.horizontal(|ui| {
                ui.label(label.as_str());
                let r = ui.text_edit_singleline(text);
                out.rects.push((format!("field {label}"), r.rect));
            });
            let r = ui.button(button.as_str());
            out.rects.push((format!("button {button}"), r.rect));
            if r.clicked() {
                out.pending.push((cb, Arg::Text(text.clone())));
                *close = true;
            }
        }
    }
}

/// The scene image, fitted to the area the panels leave, and drags over it.
fn scene(ui: &mut egui::Ui, m: &Model, texture: &mut Option<(u64, TextureHandle)>, out: &mut Interaction) {
    egui::CentralPanel::default().frame(egui::Frame::NONE).show(ui, |ui| {
        let avail = ui.available_size();
        let ppp = ui.ctx().pixels_per_point();
        out.scene_px = Some(((avail.x * ppp).round().max(1.0) as u32, (avail.y * ppp).round().max(1.0) as u32));
        if let Some(image) = &m.image {
            if texture.as_ref().is_none_or(|(g, _)| *g != m.image_generation) {
                let t = ui.ctx().load_texture("scene", image_to_egui(image, &m.image_output), TextureOptions::NEAREST);
                *texture = Some((m.image_generation, t));
            }
        }
        let rect = ui.available_rect_before_wrap();
        out.rects.push(("area scene".into(), rect));
        let response = ui.allocate_rect(rect, egui::Sense::drag());
        if let Some((_, t)) = texture {
            // Aspect-preserving fit, centred (1:1 when the image was rendered for
            // this size, which is what frames and render functions do).
            let ts = t.size_vec2();
            let s = (rect.width() / ts.x).min(rect.height() / ts.y);
            let r = egui::Rect::from_center_size(rect.center(), ts * s);
            ui.painter().image(
                t.id(),
                r,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                Color32::WHITE,
            );
            out.rects.push(("image scene".into(), r));
        }
        if response.dragged_by(egui::PointerButton::Primary) {
            out.dragging = true;
            if let (Some(cb), Some(pos)) = (&m.on_drag, response.interact_pointer_pos()) {
                let d = response.drag_delta() * ppp;
                if d != egui::Vec2::ZERO {
                    let p = (pos - rect.min) * ppp;
                    let (w, h) = (rect.width() * ppp, rect.height() * ppp);
                    out.pending.push((cb.clone(), Arg::Drag { dx: d.x, dy: d.y, x: p.x, y: p.y, w, h }));
                }
            }
        }
        if response.drag_stopped_by(egui::PointerButton::Primary) {
            if let Some(cb) = &m.on_drag_end {
                out.pending.push((cb.clone(), Arg::None));
            }
        }
    });
}
