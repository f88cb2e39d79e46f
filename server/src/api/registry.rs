//! The route registry: one table of endpoints from which both the axum router and the
//! OpenAPI document are built.
//!
//! Each entry is one `utoipa_axum::routes!(…)` of the handlers on one path: the method and
//! path come from the handler's `#[utoipa::path]` attribute, so a handler cannot be routed
//! without being documented, nor documented without being routed. [`Registry`] offers no
//! other way to add a route.

use axum::Router;
use utoipa::openapi::{Components, OpenApi, OpenApiBuilder};
use utoipa_axum::router::UtoipaMethodRouter;

/// The endpoints registered so far: the router and the document's paths and schemas.
pub struct Registry<S> {
    router: Router<S>,
    doc: OpenApi,
}

impl<S: Clone + Send + Sync + 'static> Default for Registry<S> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S: Clone + Send + Sync + 'static> Registry<S> {
    /// No endpoints yet.
    pub fn new() -> Self {
        Self {
            router: Router::new(),
            doc: OpenApiBuilder::new().build(),
        }
    }

    /// Adds the handlers of one `routes!(…)`: every method they answer, on their path, to
    /// the router, and their operations and schemas to the document. The handlers of one
    /// call share one path (`routes!` would route every handler on every path otherwise).
    pub fn routes(mut self, (schemas, paths, method_router): UtoipaMethodRouter<S>) -> Self {
        // A programming error in the table below, not input: every test that builds the API
        // would fail on it.
        assert!(
            paths.paths.len() == 1,
            "one routes!(…) per path: {:?}",
            paths.paths.keys().collect::<Vec<_>>()
        );
        for path in paths.paths.keys() {
            self.router = self.router.route(&router_path(path), method_router.clone());
        }
        for (path, item) in paths.paths {
            match self.doc.paths.paths.get_mut(&path) {
                Some(existing) => existing.merge_operations(item),
                None => {
                    self.doc.paths.paths.insert(path, item);
                }
            }
        }
        self.doc
            .components
            .get_or_insert_with(Components::new)
            .schemas
            .extend(schemas);
        self
    }

    /// The router of every registered endpoint (paths as registered, no fallbacks).
    pub fn into_router(self) -> Router<S> {
        self.router
    }

    /// The document's paths and the schemas their handlers name.
    pub fn into_openapi(self) -> OpenApi {
        self.doc
    }
}

/// The router's form of a documented path. The router matches whole segments only, so a
/// parameter with a literal suffix in its segment (`{name}.png`) becomes the whole segment
/// (`{name}`); its handler checks the suffix.
pub fn router_path(path: &str) -> String {
    path.split('/')
        .map(
            |segment| match (segment.starts_with('{'), segment.find('}')) {
                (true, Some(end)) => &segment[..=end],
                _ => segment,
            },
        )
        .collect::<Vec<_>>()
        .join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suffixed_parameters_take_the_whole_segment() {
        assert_eq!(
            router_path("/runs/{id}/plots/{name}.png"),
            "/runs/{id}/plots/{name}"
        );
        assert_eq!(router_path("/routes/{id}"), "/routes/{id}");
        assert_eq!(
            router_path("/runs/{id}/telemetry.csv"),
            "/runs/{id}/telemetry.csv"
        );
        assert_eq!(router_path("/health"), "/health");
    }
}
