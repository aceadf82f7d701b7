//! The service in-process: `service::serve` on 127.0.0.1:0 in the test's runtime, with a
//! client that keeps its connections alive.

use std::time::Duration;

use gnrad::service::{self, Config};
use tokio::sync::oneshot;

use super::http::{Client, RequestBuilder};
use super::scripts::temp_dir;

pub struct Server {
    pub base: String,
    pub client: Client,
    stop: Option<oneshot::Sender<()>>,
    done: Option<tokio::task::JoinHandle<anyhow::Result<()>>>,
}

/// The default configuration with a store of its own (a fresh data directory, with a
/// small disk reserve: the directories of many tests add up).
pub fn fresh_config(name: &str) -> Config {
    Config { data_dir: temp_dir(name), disk_reserve: 256 << 10, ..Config::default() }
}

impl Server {
    /// Binds a free port and serves `config` on it until [`Server::stop`].
    pub async fn start(config: Config) -> Server {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("a free port");
        let base = format!("http://{}", listener.local_addr().expect("a bound address"));
        let (stop, stopped) = oneshot::channel::<()>();
        let done = tokio::spawn(service::serve(listener, config, async {
            let _ = stopped.await;
        }));
        Server { base, client: Client::new(), stop: Some(stop), done: Some(done) }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    pub fn get(&self, path: &str) -> RequestBuilder {
        self.client.get(self.url(path))
    }

    pub fn post(&self, path: &str) -> RequestBuilder {
        self.client.post(self.url(path))
    }

    pub fn delete(&self, path: &str) -> RequestBuilder {
        self.client.delete(self.url(path))
    }

    pub fn request(&self, method: &str, path: &str) -> RequestBuilder {
        self.client.request(method, self.url(path))
    }

    /// Shuts the server down and waits until it and its workers have stopped.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(done) = self.done.take() {
            let finished = tokio::time::timeout(Duration::from_secs(20), done).await.expect("server stops promptly");
            finished.expect("the server task does not panic").expect("the server stops without an error");
        }
    }
}
