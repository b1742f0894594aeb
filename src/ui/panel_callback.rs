//! The egui-wgpu paint callback that draws one compare-view panel with the
//! [`Renderer`] kept in the egui renderer's callback resources.

use crate::gpu::{PanelSpec, Renderer, wgpu};
use eframe::egui_wgpu;

/// An egui-wgpu paint callback that draws one panel with the [`Renderer`]
/// kept in the egui renderer's callback resources.
pub struct PanelCallback {
    /// Panel slot (its uniform buffer).
    pub index: usize,
    /// What it shows.
    pub spec: PanelSpec,
    /// Fit slots.
    pub fit_a: Option<usize>,
    /// Fit slots.
    pub fit_b: Option<usize>,
}

impl egui_wgpu::CallbackTrait for PanelCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(r) = resources.get_mut::<Renderer>() {
            r.prepare_panel(device, queue, self.index, &self.spec);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(r) = resources.get::<Renderer>() {
            r.paint(pass, self.index, self.fit_a, self.fit_b);
        }
    }
}
