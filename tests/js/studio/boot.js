// Boots Foxglove Studio 1.48 (its web bundle's App component) the way its own web build
// does, with two test-friendly parts: an in-memory layout storage holding the layout
// served at /layout.json (selected as the current layout), and an in-memory app
// configuration. The data source comes from the page URL (?ds=remote-file&ds.url=... for a
// file, ?ds=foxglove-websocket&ds.url=ws://... for a live server).
(async () => {
  const studio = window;  // the UMD bundle puts its exports on the global object
  const layoutData = await (await fetch("/layout.json")).json();
  const now = new Date().toISOString();
  const layout = {
    id: "wmr", name: "wmr-mujoco", permission: "CREATOR_WRITE",
    baseline: { data: layoutData, savedAt: now }, working: undefined, syncInfo: undefined,
  };

  class MemoryLayoutStorage {
    constructor() { this.byNamespace = new Map(); }
    ns(namespace) {
      if (!this.byNamespace.has(namespace)) this.byNamespace.set(namespace, new Map([["wmr", layout]]));
      return this.byNamespace.get(namespace);
    }
    async list(namespace) { return [...this.ns(namespace).values()]; }
    async get(namespace, id) { return this.ns(namespace).get(id); }
    async put(namespace, value) { this.ns(namespace).set(value.id, value); return value; }
    async delete(namespace, id) { this.ns(namespace).delete(id); }
    async migrateUnnamespacedLayouts() {}
    async importLayouts() {}
  }

  class MemoryAppConfiguration {
    constructor(values) { this.values = new Map(Object.entries(values)); this.listeners = new Map(); }
    get(key) { return this.values.get(key); }
    async set(key, value) {
      this.values.set(key, value);
      for (const cb of this.listeners.get(key) ?? []) cb(value);
    }
    addChangeListener(key, cb) {
      if (!this.listeners.has(key)) this.listeners.set(key, new Set());
      this.listeners.get(key).add(cb);
    }
    removeChangeListener(key, cb) { this.listeners.get(key)?.delete(cb); }
  }

  localStorage.setItem("studio.profile-data", JSON.stringify({ currentLayoutId: "wmr" }));
  await studio.initI18n();
  const element = window.React.createElement(studio.App, {
    deepLinks: [window.location.href],
    dataSources: [new studio.RemoteDataSourceFactory(), new studio.McapLocalDataSourceFactory(),
                  new studio.FoxgloveWebSocketDataSourceFactory()],
    appConfiguration: new MemoryAppConfiguration({ "ui.colorScheme": "light", timezone: "UTC" }),
    layoutStorage: new MemoryLayoutStorage(),
    extensionLoaders: [],
    enableLaunchPreferenceScreen: false,
    enableGlobalCss: true,
  });
  window.ReactDOM.render(element, document.getElementById("root"));
  window.__wmrBooted = true;
})().catch((err) => {
  window.__wmrBootError = String(err && err.stack ? err.stack : err);
  console.error("boot failed", err);
});
