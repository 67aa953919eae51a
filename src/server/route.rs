//! The service's routes as the pipeline dispatches them: a path template and
//! a handler per method, each called directly by [`super::layers::App`].
//! The pipeline matches a request's path once, and that one match gives both
//! the route it counts the request under and the handler it calls: there is
//! no router in between, matching the path a second time and storing its
//! parameters in the request's extensions.
//!
//! Besides calling the handler, the dispatch does what a router would: `HEAD`
//! goes to the `GET` handler (the body dropped, its length kept), a method a
//! route has no handler for is 405 with `Allow`, and the one parameter a
//! template may have (`{id}`) is handed to the handler's [`PathParam`] as its
//! place in the path, percent-decoded only when the handler reads it.
//!
//! [`PathParam`]: super::extract::PathParam

use super::extract::Routed;
use axum::extract::Request;
use axum::http::Method;
use axum::response::Response;
use std::future::Future;
use std::pin::Pin;

/// A handler's answer, as axum's [`Handler`](axum::handler::Handler) gives it
/// for an `async fn`.
pub type HandlerFuture = Pin<Box<dyn Future<Output = Response> + Send>>;

/// A handler as the pipeline calls it (see [`endpoint!`]).
pub type Endpoint = fn(Request, Routed) -> HandlerFuture;

/// The [`Endpoint`] of an `async fn` handler whose extractors read
/// [`Routed`]: axum's own `Handler::call`, which runs the extractors and
/// the handler.
macro_rules! endpoint {
    ($handler:path) => {{
        let endpoint: $crate::server::route::Endpoint =
            |req, state| ::axum::handler::Handler::call($handler, req, state);
        endpoint
    }};
}
pub(crate) use endpoint;

/// A route's handlers, by method.
#[derive(Debug, Clone, Copy, Default)]
pub struct Methods {
    get: Option<Endpoint>,
    post: Option<Endpoint>,
    delete: Option<Endpoint>,
}

impl Methods {
    /// The handler of `method`: `HEAD` is answered by the `GET` handler.
    pub fn of(&self, method: &Method) -> Option<Endpoint> {
        match *method {
            Method::GET | Method::HEAD => self.get,
            Method::POST => self.post,
            Method::DELETE => self.delete,
            _ => None,
        }
    }

    /// The `Allow` header of a 405 from this route: the methods it answers.
    pub fn allow(&self) -> &'static str {
        match (
            self.get.is_some(),
            self.post.is_some(),
            self.delete.is_some(),
        ) {
            (true, false, false) => "GET, HEAD",
            (false, true, false) => "POST",
            (false, false, true) => "DELETE",
            (true, true, false) => "GET, HEAD, POST",
            (true, false, true) => "GET, HEAD, DELETE",
            (false, true, true) => "POST, DELETE",
            (true, true, true) => "GET, HEAD, POST, DELETE",
            (false, false, false) => "",
        }
    }
}

/// A route: its path template (`/v1/libraries/{id}/decide`, in the
/// template syntax of `matchit`, axum's matcher) and its handlers.
#[derive(Debug, Clone, Copy)]
pub struct Route {
    /// The template, which is also the name the route is counted under.
    pub template: &'static str,
    /// Its handlers.
    pub methods: Methods,
}

impl Route {
    /// A route of `template`, no method answered yet.
    pub fn new(template: &'static str) -> Route {
        Route {
            template,
            methods: Methods::default(),
        }
    }

    /// `GET` (and `HEAD`) answered by `handler`.
    pub fn get(mut self, handler: Endpoint) -> Route {
        self.methods.get = Some(handler);
        self
    }

    /// `POST` answered by `handler`.
    pub fn post(mut self, handler: Endpoint) -> Route {
        self.methods.post = Some(handler);
        self
    }

    /// `DELETE` answered by `handler`.
    pub fn delete(mut self, handler: Endpoint) -> Route {
        self.methods.delete = Some(handler);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nothing(_: Request, _: Routed) -> HandlerFuture {
        Box::pin(async { Response::new(axum::body::Body::empty()) })
    }

    /// HEAD goes to GET; Allow lists what a route answers.
    #[test]
    fn methods_and_allow() {
        let r = Route::new("/x").get(nothing).post(nothing);
        assert!(r.methods.of(&Method::HEAD).is_some());
        assert!(r.methods.of(&Method::GET).is_some());
        assert!(r.methods.of(&Method::DELETE).is_none());
        assert!(r.methods.of(&Method::OPTIONS).is_none());
        assert_eq!(r.methods.allow(), "GET, HEAD, POST");
        assert_eq!(Route::new("/y").delete(nothing).methods.allow(), "DELETE");
    }
}
