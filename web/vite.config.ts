import { defineConfig } from 'vite';

// `npm run dev` proxies the API to a locally running `convoy serve` (default bind).
const server = process.env.CONVOY_URL ?? 'http://127.0.0.1:8080';

export default defineConfig({
  base: '/',
  build: { outDir: 'dist', emptyOutDir: true, target: 'es2022', sourcemap: true },
  server: {
    proxy: { '/api': { target: server, ws: true, changeOrigin: true } },
  },
});
