-- Binary (precompiled) chunks are refused in every mode: Lua's bytecode loader trusts
-- its input, and mutated bytecode crashes the process. These wrappers force mode 't' on
-- load, loadfile, dofile and require's Lua searcher, and say which chunk was refused.
-- They keep each function's arity rules: load and loadfile treat an explicit nil `env`
-- differently from a missing one, so the wrappers pass on exactly what they got.
local load, loadfile, select, type, tostring, error = load, loadfile, select, type, tostring, error
local find, format, sub = string.find, string.format, string.sub
local package = package

local function refused(what)
  return what .. ': binary (precompiled) Lua chunks are refused; grsh runs Lua source text only'
end

-- The mode to pass on: 't' when text was allowed, nil when the caller allowed only binary.
local function text_mode(mode)
  if mode == nil then return 't' end
  if type(mode) ~= 'string' then return mode end -- let Lua name the bad argument
  if find(mode, 't', 1, true) then return 't' end
  return nil
end

local function is_binary_refusal(message)
  return type(message) == 'string' and find(message, 'attempt to load a binary chunk', 1, true) ~= nil
end

local function chunk_label(chunk, name)
  if type(name) == 'string' then
    local first = sub(name, 1, 1)
    if first == '=' or first == '@' then name = sub(name, 2) end
    return format('load: chunk "%s"', name)
  end
  return type(chunk) == 'function' and 'load: chunk (from a function)' or 'load: chunk (from a string)'
end

_G.load = function(chunk, ...)
  local n = select('#', ...)
  local name, mode, env = ...
  local m = text_mode(mode)
  if m == nil then return nil, refused(chunk_label(chunk, name)) end
  local f, e
  if n >= 3 then f, e = load(chunk, name, m, env) else f, e = load(chunk, name, m) end
  if f == nil and is_binary_refusal(e) then e = refused(chunk_label(chunk, name)) end
  return f, e
end

local function loadfile_text(filename, ...)
  local n = select('#', ...)
  local mode, env = ...
  local what = filename == nil and 'stdin' or tostring(filename)
  local m = text_mode(mode)
  if m == nil then return nil, refused(what) end
  local f, e
  if n >= 2 then f, e = loadfile(filename, m, env) else f, e = loadfile(filename, m) end
  if f == nil and is_binary_refusal(e) then e = refused(what) end
  return f, e
end
_G.loadfile = loadfile_text

_G.dofile = function(filename)
  local f, e = loadfile_text(filename)
  if f == nil then error(e, 2) end
  return f()
end

-- require's second searcher (Lua files on package.path) loads with mode "bt"; this one
-- finds the same file and loads it as text.
local searchers = package.searchers
searchers[2] = function(name)
  local path, err = package.searchpath(name, package.path)
  if path == nil then return err end
  local f, e = loadfile(path, 't')
  if f == nil then
    if is_binary_refusal(e) then e = refused(path) end
    error(format("error loading module '%s' from file '%s':\n\t%s", name, path, e), 0)
  end
  return f, path
end
