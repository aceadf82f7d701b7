//! Jobs over the HTTP API: submit a script, read a job, poll until it gets somewhere.

use std::time::{Duration, Instant};

use serde_json::Value;

use super::http::{Client, Response};
use super::server::Server;

/// Where the API is: a base URL (`http://HOST:PORT`), whose calls each take a fresh
/// client, or an in-process [`Server`], whose calls reuse its client's connections.
pub trait Api {
    fn base(&self) -> &str;
    fn client(&self) -> Client;
}

impl Api for str {
    fn base(&self) -> &str {
        self
    }
    fn client(&self) -> Client {
        Client::new()
    }
}

impl Api for String {
    fn base(&self) -> &str {
        self
    }
    fn client(&self) -> Client {
        Client::new()
    }
}

impl Api for Server {
    fn base(&self) -> &str {
        &self.base
    }
    fn client(&self) -> Client {
        self.client.clone()
    }
}

/// POSTs a script to `/v1/jobs` and returns the response, whatever it is.
pub async fn post_script(api: &(impl Api + ?Sized), script: impl AsRef<[u8]>) -> Response {
    let r =
        api.client().post(format!("{}/v1/jobs", api.base())).header("Content-Type", "text/plain").body(script.as_ref());
    r.send().await.expect("POST /v1/jobs answers")
}

/// Submits a script, which must be accepted (202), and returns the new job's id.
pub async fn submit(api: &(impl Api + ?Sized), script: &str) -> String {
    let r = post_script(api, script).await;
    assert_eq!(r.status(), 202);
    let job = r.json().await;
    job["id"].as_str().unwrap_or_else(|| panic!("a job id in {job}")).to_string()
}

/// The body of a response as JSON; panics, showing the body, when it is not.
pub async fn json(r: Response) -> Value {
    r.json().await
}

pub async fn job(api: &(impl Api + ?Sized), id: &str) -> Value {
    let r = api.client().get(format!("{}/v1/jobs/{id}", api.base())).send().await;
    r.expect("GET /v1/jobs/{id} answers").json().await
}

/// Polls until `done(job)` holds.
pub async fn wait_for(api: &(impl Api + ?Sized), id: &str, timeout: Duration, done: impl Fn(&Value) -> bool) -> Value {
    let start = Instant::now();
    loop {
        let j = job(api, id).await;
        if done(&j) {
            return j;
        }
        assert!(start.elapsed() < timeout, "job {id} did not get there in {timeout:?}: {j}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

pub fn finished(j: &Value) -> bool {
    matches!(j["status"].as_str(), Some("succeeded" | "failed" | "canceled"))
}

/// A predicate for [`wait_for`]: the job is in `status`.
pub fn status_is(status: &'static str) -> impl Fn(&Value) -> bool {
    move |j| j["status"] == status
}
