//! The editor's data source in the browser: the `volt serve` API over HTTP (gloo-net's
//! fetch), relative to the page's origin. Replies land in an inbox that the app polls each
//! frame; each one wakes the app. A fetch that does not reach the server is reported as
//! unreachable, so the app shows its banner and retries.

use std::cell::RefCell;
use std::rc::Rc;

use gloo_net::http::Request as HttpRequest;
use volt_app::api::{error_message, parse_reply, url_path, DataSource, Failure, FailureKind, Reply, Request};
use wasm_bindgen::JsCast;

type Answer = (Request, Result<Reply, Failure>);

pub struct HttpSource {
    inbox: Rc<RefCell<Vec<Answer>>>,
    ctx: egui::Context,
}

impl HttpSource {
    pub fn new(ctx: egui::Context) -> Self {
        HttpSource { inbox: Rc::default(), ctx }
    }
}

async fn fetch(request: &Request) -> Result<Reply, Failure> {
    let url = url_path(request);
    let unreachable = |e: gloo_net::Error| Failure::new(FailureKind::Unreachable, format!("{url}: {e}"));
    let call = match request {
        Request::SaveHuman { json, based_on, .. } => {
            let put = HttpRequest::put(&url).header("Content-Type", "application/json");
            let put = match based_on {
                Some(revision) => put.header("If-Match", &format!("\"{revision}\"")),
                None => put.header("If-None-Match", "*"),
            };
            put.body(json.as_str()).map_err(unreachable)?.send().await
        }
        _ => HttpRequest::get(&url).send().await,
    };
    let response = call.map_err(unreachable)?;
    let status = response.status();
    let body = response.binary().await.map_err(unreachable)?;
    if !(200..300).contains(&status) {
        return Err(Failure::from_status(status, format!("{} (HTTP {status})", error_message(&body))));
    }
    parse_reply(request, &body)
}

impl DataSource for HttpSource {
    fn send(&mut self, request: Request) {
        let (inbox, ctx) = (self.inbox.clone(), self.ctx.clone());
        wasm_bindgen_futures::spawn_local(async move {
            let reply = fetch(&request).await;
            inbox.borrow_mut().push((request, reply));
            ctx.request_repaint();
        });
    }

    fn poll(&mut self) -> Vec<Answer> {
        self.inbox.borrow_mut().drain(..).collect()
    }

    fn offers_download(&self) -> bool {
        true
    }

    /// A Blob behind an object URL, clicked through a temporary link.
    fn download(&mut self, file_name: &str, text: &str) {
        let done = (|| -> Option<()> {
            let parts = js_sys::Array::of1(&text.into());
            let options = web_sys::BlobPropertyBag::new();
            options.set_type("application/json");
            let blob = web_sys::Blob::new_with_str_sequence_and_options(&parts, &options).ok()?;
            let url = web_sys::Url::create_object_url_with_blob(&blob).ok()?;
            let document = web_sys::window()?.document()?;
            let link: web_sys::HtmlAnchorElement = document.create_element("a").ok()?.dyn_into().ok()?;
            link.set_href(&url);
            link.set_download(file_name);
            link.click();
            web_sys::Url::revoke_object_url(&url).ok()
        })();
        if done.is_none() {
            web_sys::console::error_1(&format!("volt-web: could not offer {file_name} as a download").into());
        }
    }
}
