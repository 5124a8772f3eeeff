//! volt-web: the browser entry point. trunk builds this crate to WebAssembly (see
//! `trunk.toml` and `web/index.html`); it starts [`volt_app::VoltApp`] on the page's canvas
//! over the `volt serve` API of the page's own server.

#[cfg(target_arch = "wasm32")]
mod http_source;

#[cfg(target_arch = "wasm32")]
fn main() {
    use wasm_bindgen::JsCast;

    // The app's log lines (e.g. the renderer it draws with) go to the browser console.
    let _ = eframe::WebLogger::init(log::LevelFilter::Info);
    wasm_bindgen_futures::spawn_local(async {
        let canvas = web_sys::window()
            .and_then(|w| w.document())
            .and_then(|d| d.get_element_by_id("volt_canvas"))
            .and_then(|e| e.dyn_into::<web_sys::HtmlCanvasElement>().ok());
        let Some(canvas) = canvas else {
            web_sys::console::error_1(&"volt-web: the page has no <canvas id=\"volt_canvas\">".into());
            return;
        };
        let started = eframe::WebRunner::new()
            .start(
                canvas,
                eframe::WebOptions::default(),
                Box::new(|cc| {
                    Ok(Box::new(volt_app::VoltApp::with_source(http_source::HttpSource::new(cc.egui_ctx.clone()))))
                }),
            )
            .await;
        let status = web_sys::window().and_then(|w| w.document()).and_then(|d| d.get_element_by_id("volt_status"));
        match (started, status) {
            (Ok(()), Some(status)) => status.remove(),
            (Err(error), status) => {
                let message = format!("volt-web could not start: {error:?}");
                web_sys::console::error_1(&message.clone().into());
                if let Some(status) = status {
                    status.set_text_content(Some(&message));
                }
            }
            (Ok(()), None) => {}
        }
    });
}

#[cfg(not(target_arch = "wasm32"))]
fn main() {
    eprintln!("volt-web is the browser build of the VOLT app: run `trunk build` or `trunk serve` at the repository root; for the desktop app run `volt app`.");
    std::process::exit(2);
}
