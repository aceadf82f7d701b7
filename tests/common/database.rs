//! PostgreSQL for the tests: a fresh database per test (or a loud skip without a
//! server), and a relay to it the test can cut, to play the database going away.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// A fresh, empty database for one test, or `None` (skipped) without a server.
pub fn fresh_database(test: &str) -> Option<String> {
    let Ok(base) = std::env::var("GNRAD_TEST_DATABASE_URL") else {
        if std::env::var("GNRAD_REQUIRE_POSTGRES").is_ok_and(|v| v == "1") {
            panic!("GNRAD_REQUIRE_POSTGRES=1 but GNRAD_TEST_DATABASE_URL is not set");
        }
        eprintln!("\n*** SKIPPED {test}: GNRAD_TEST_DATABASE_URL is not set (see scripts/postgres-server.sh) ***\n");
        return None;
    };
    let name = format!("gnrad_t_{}", uuid::Uuid::new_v4().simple());
    let mut admin = postgres::Client::connect(&base, postgres::NoTls).expect("the test database server answers");
    admin.batch_execute(&format!("CREATE DATABASE {name}")).expect("create a test database");
    let (prefix, _) = base.rsplit_once('/').expect("a database URL ends in /DBNAME");
    Some(format!("{prefix}/{name}"))
}

/// A TCP relay to the database that the test can cut and restore, to play the
/// database going away and coming back.
pub struct Relay {
    pub addr: SocketAddr,
    open: Arc<AtomicBool>,
}

impl Relay {
    /// A relay to the server of `url` (`postgres://USER@HOST:PORT/DB`), and the URL of
    /// the same database through it.
    pub async fn before(url: &str) -> (Relay, String) {
        let (user, rest) = url.split_once('@').expect("a database URL with USER@");
        let (host_port, db) = rest.split_once('/').expect("a database URL ends in /DBNAME");
        let relay = Relay::start(host_port.to_string()).await;
        let relayed = format!("{user}@{}/{db}", relay.addr);
        (relay, relayed)
    }

    async fn start(target: String) -> Relay {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("a free port");
        let addr = listener.local_addr().expect("a bound address");
        let open = Arc::new(AtomicBool::new(true));
        let flag = open.clone();
        tokio::spawn(async move {
            loop {
                let Ok((mut inbound, _)) = listener.accept().await else { return };
                if !flag.load(Ordering::SeqCst) {
                    continue; // dropped: the connection is refused
                }
                let target = target.clone();
                let flag = flag.clone();
                tokio::spawn(async move {
                    let Ok(mut outbound) = tokio::net::TcpStream::connect(&target).await else { return };
                    let copy = tokio::io::copy_bidirectional(&mut inbound, &mut outbound);
                    let watch = async {
                        while flag.load(Ordering::SeqCst) {
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                    };
                    tokio::select! { _ = copy => {}, _ = watch => {} }
                });
            }
        });
        Relay { addr, open }
    }

    /// Open: connections pass. Closed: open ones are cut and new ones dropped.
    pub fn set_open(&self, open: bool) {
        self.open.store(open, Ordering::SeqCst);
    }
}
