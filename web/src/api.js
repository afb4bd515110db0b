// The viewer's only way to the server: JSON (and one binary export) under
// /api/v1 of the page's own origin. Every request carries the pinned map
// version, so that a version committed while the page is open never mixes
// with the one on screen, and the bearer token when the server needs one.

const TOKEN_KEY = 'mcoo.token';

export class ApiError extends Error {
  constructor(status, code, message, path) {
    super(message);
    this.name = 'ApiError';
    this.status = status;
    this.code = code;
    this.path = path;
  }
}

export class Api {
  // token: from ?token= (wins) or what an earlier prompt stored for this tab.
  constructor({ base = '/api/v1', token = null, version = null } = {}) {
    this.base = base;
    this.token = token || sessionStorage.getItem(TOKEN_KEY) || null;
    this.version = version;
    this.tokenPrompt = null;
  }

  url(path, params = {}) {
    const url = new URL(this.base + path, window.location.origin);
    const all = { ...params };
    // A caller passing `version` (even undefined) overrides the pinned one.
    if (this.version !== null && this.version !== undefined && !('version' in all)) {
      all.version = this.version;
    }
    for (const [name, value] of Object.entries(all)) {
      if (value === undefined || value === null) continue;
      if (Array.isArray(value)) {
        for (const item of value) url.searchParams.append(name, String(item));
      } else {
        url.searchParams.set(name, String(value));
      }
    }
    return url;
  }

  // GET (or POST with `body`) and decode; `as` is 'json' or 'arrayBuffer'.
  // A 401 asks the user for the token once (shared by concurrent requests)
  // and retries.
  async request(path, { params = {}, body = undefined, as = 'json', retried = false } = {}) {
    const url = this.url(path, params);
    const headers = { Accept: as === 'json' ? 'application/json' : '*/*' };
    if (this.token) headers.Authorization = `Bearer ${this.token}`;
    const init = { headers };
    if (body !== undefined) {
      init.method = 'POST';
      headers['Content-Type'] = 'application/json';
      init.body = JSON.stringify(body);
    }
    let response;
    try {
      response = await fetch(url, init);
    } catch (error) {
      throw new ApiError(0, 'network', `cannot reach the server (${error.message})`, path);
    }
    if (response.status === 401 && !retried) {
      if (await this.askToken()) return this.request(path, { params, body, as, retried: true });
    }
    if (!response.ok) {
      let code = 'error';
      let message = `HTTP ${response.status}`;
      try {
        const answer = await response.json();
        if (answer && answer.error) {
          code = answer.error.code || code;
          message = answer.error.message || message;
        }
      } catch (ignored) {
        // Not a JSON error body: keep the status.
      }
      throw new ApiError(response.status, code, `${path}: ${message}`, path);
    }
    return as === 'json' ? response.json() : response.arrayBuffer();
  }

  askToken() {
    if (!this.tokenPrompt) {
      this.tokenPrompt = Promise.resolve().then(() => {
        const entered = window.prompt('This mcoo server needs a bearer token:', '');
        if (!entered) return false;
        this.token = entered.trim();
        sessionStorage.setItem(TOKEN_KEY, this.token);
        return true;
      }).finally(() => {
        // A later 401 (a wrong token) may ask again.
        setTimeout(() => { this.tokenPrompt = null; }, 0);
      });
    }
    return this.tokenPrompt;
  }

  map(params = {}) { return this.request('/map', { params }); }
  health() { return this.request('/health', { params: { version: undefined } }); }
  node(id) { return this.request(`/nodes/${encodeURIComponent(id)}`); }
  search(text, k) { return this.request('/search', { params: { q: text, k } }); }
  // A node with its embedding vector (node.embedding).
  nodeWithEmbedding(id) {
    return this.request(`/nodes/${encodeURIComponent(id)}`, { params: { embedding: true } });
  }
  // Nearest nodes of the layer by cosine similarity to `embedding`.
  searchEmbedding(embedding, k, layer = 'object') {
    const body = { embedding, k, layer };
    if (this.version !== null && this.version !== undefined) body.version = this.version;
    return this.request('/search', { body, params: { version: undefined } });
  }

  // Every node of a type with its attributes. The first page tells the
  // total; the remaining pages are fetched by offset, a few at a time.
  async listAll(type, pageSize, onProgress) {
    const first = await this.request('/nodes', {
      params: { type, attributes: true, limit: pageSize, offset: 0 },
    });
    const nodes = first.nodes.slice();
    onProgress?.(nodes.length, first.total);
    const offsets = [];
    for (let offset = first.count; offset < first.total; offset += pageSize) offsets.push(offset);
    const concurrency = 4;
    const pages = new Array(offsets.length);
    let next = 0;
    let done = nodes.length;
    const worker = async () => {
      while (next < offsets.length) {
        const index = next++;
        const page = await this.request('/nodes', {
          params: { type, attributes: true, limit: pageSize, offset: offsets[index] },
        });
        pages[index] = page.nodes;
        done += page.nodes.length;
        onProgress?.(done, first.total);
      }
    };
    await Promise.all(Array.from({ length: Math.min(concurrency, offsets.length) }, worker));
    for (const page of pages) nodes.push(...page);
    return nodes;
  }

  // The map points as binary PLY (27 bytes a point): the compact form the
  // API has (JSON would be ~4x larger and slow to parse).
  points() {
    return this.request('/export', { params: { format: 'ply', layer: 'point' }, as: 'arrayBuffer' });
  }
}
